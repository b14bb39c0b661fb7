"""The one bench registry: every row of ``rosebot bench``, the function that prepares it, and how rows are timed.

A row group is a function ``() -> list[(name, callable)]`` that prepares its inputs once and returns, for
each row, a callable running that stage once. ``BENCH_GROUPS`` lists every group with the names of the
rows it returns, in table order, so that ``--only`` prepares only the groups it needs and an unknown
prefix is refused before anything is prepared. Fast stages are timed in batches so that each timed run
lasts >= 2 ms.
"""

from __future__ import annotations

import importlib
import os
import platform
import statistics
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from rosebot.sim.errors import SimError

__all__ = ["BENCH_GROUPS", "BenchGroup", "format_table", "row_names", "run_bench", "time_case"]

BenchCase = tuple[str, Callable[[], object]]


@dataclass(frozen=True)
class BenchGroup:
    """Rows prepared together: ``module:function`` returning them, and their names in table order."""

    module: str
    function: str
    rows: tuple[str, ...]
    #: For rows that take seconds: at most this many timed runs, and no warm-up run (None: as asked, warmed up).
    max_runs: int | None = None

    def cases(self) -> list[BenchCase]:
        """Return the prepared (name, callable) rows of this group."""
        return getattr(importlib.import_module(self.module), self.function)()


#: Every bench row of rosebot, by the group that prepares it (control and vision rows live in their pure
#: packages, so that they run on a real arm or real images without the simulator).
BENCH_GROUPS: tuple[BenchGroup, ...] = (
    BenchGroup("rosebot.sim.bench.scene_rows", "scene_cases",
               ("render.stereo_pair", "physics.step", "kinematics.fk_jacobian")),
    BenchGroup("rosebot.sim.bench.scene_rows", "msaa_cases", ("render.stereo_pair_msaa4",)),
    BenchGroup("rosebot.sim.bench.scene_rows", "dataset_cases", ("plant.generate", "plant.mesh", "dataset.sample")),
    BenchGroup("rosebot.control.bench", "bench_cases", ("control.ik", "control.trajectory", "control.cut")),
    BenchGroup("rosebot.vision.bench", "bench_cases",
               ("vision.segment", "vision.disparity", "vision.fuse", "vision.skeleton", "vision.branches",
                "vision.reconstruct_3d", "vision.reconstruct", "vision.reconstruct_parallel")),
    BenchGroup("rosebot.sim.bench.vision_rendered", "bench_cases", ("vision.reconstruct_rendered",)),
    BenchGroup("rosebot.sim.bench.episode_rows", "bench_cases", ("episode.five_cuts",), max_runs=3),
    BenchGroup("rosebot.sim.bench.episode_rows", "oracle_cases",
               ("episode.oracle_five_cuts_rigid", "episode.oracle_five_cuts_compliant"), max_runs=3),
    BenchGroup("rosebot.sim.bench.env_rows", "bench_cases", ("env.rose_servo_step",)),
)


def row_names(groups: tuple[BenchGroup, ...] = BENCH_GROUPS) -> tuple[str, ...]:
    """Return the name of every registered row, in table order, without preparing any."""
    return tuple(name for g in groups for name in g.rows)


def time_case(fn: Callable[[], object], runs: int, min_run_s: float = 0.002, warmup: bool = True) -> dict:
    """Return {median_ms, min_ms, max_ms, runs, run_ms} of ``fn`` per call, batching calls shorter than ``min_run_s``.

    ``run_ms`` lists every timed run in order (a row that runs the next seed each call: seed by seed). Without
    ``warmup`` every call is timed once (for stages that take seconds, whose first call is a real one).
    """
    if isinstance(runs, bool) or not isinstance(runs, (int, np.integer)) or runs < 1:
        raise SimError(f"runs must be a positive integer, got {runs!r}")
    batch = 1
    if warmup:
        fn()  # warm-up (JIT, caches, GL)
        t0 = time.perf_counter()
        fn()
        single = time.perf_counter() - t0
        batch = max(1, int(min_run_s / max(single, 1e-9)))
    samples = []
    for _ in range(runs):
        t0 = time.perf_counter()
        for _ in range(batch):
            fn()
        samples.append((time.perf_counter() - t0) / batch * 1000.0)
    return {"median_ms": statistics.median(samples), "min_ms": min(samples), "max_ms": max(samples), "runs": runs,
            "run_ms": samples}


def _machine() -> dict:
    import torch

    import rosebot.sim
    from rosebot.vision.segmentation import bf16_supported

    return {
        "platform": platform.platform(),
        "processor": platform.processor() or platform.machine(),
        "cpu_count": os.cpu_count(),
        "python": sys.version.split()[0],
        "numpy": np.__version__,
        "torch": torch.__version__,
        "torch_threads": torch.get_num_threads(),
        "mujoco_gl": rosebot.sim.check_gl_backend(),  # the backend off-screen rendering uses (egl when unset)
        "bf16_native": bf16_supported(),  # the segmenter runs bf16 with precision "auto" only where this is True
    }


def run_bench(runs: int = 20, only: str | None = None, groups: tuple[BenchGroup, ...] = BENCH_GROUPS) -> dict:
    """Return {"stages": [{name, median_ms, min_ms, max_ms, runs, run_ms}], "machine": {...}} for every (selected) row.

    ``only`` keeps the rows whose name starts with it; a prefix no row has is refused before any preparation.
    """
    if isinstance(runs, bool) or not isinstance(runs, (int, np.integer)) or runs < 1:
        raise SimError(f"runs must be a positive integer, got {runs!r}")
    if only is not None and not any(n.startswith(only) for n in row_names(groups)):
        raise SimError(f"only={only!r} matches no bench row; rows are {', '.join(row_names(groups))}")
    stages = []
    for group in groups:
        wanted = [n for n in group.rows if only is None or n.startswith(only)]
        if not wanted:
            continue
        cases = dict(group.cases())
        if set(cases) != set(group.rows):
            raise SimError(f"{group.module}.{group.function} returned rows {sorted(cases)}, but the registry "
                           f"lists {sorted(group.rows)}")
        for name in wanted:
            n = runs if group.max_runs is None else min(runs, group.max_runs)
            stages.append({"name": name, **time_case(cases[name], n, warmup=group.max_runs is None)})
    return {"stages": stages, "machine": _machine()}


def format_table(result: dict) -> str:
    """Return the bench result as a fixed-width text table (milliseconds)."""
    lines = [f"{'stage':<28}{'median ms':>12}{'min ms':>12}{'max ms':>12}{'runs':>7}"]
    for s in result["stages"]:
        lines.append(f"{s['name']:<28}{s['median_ms']:>12.4f}{s['min_ms']:>12.4f}{s['max_ms']:>12.4f}{s['runs']:>7}")
    return "\n".join(lines)
