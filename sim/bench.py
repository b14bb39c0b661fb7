"""``rosebot bench``: a table of stage timings (median/min/max ms) collected from every package.

A bench module exposes ``bench_cases() -> list[(name, callable)]``; the callable runs the stage once on
inputs prepared beforehand. Fast stages are timed in batches so that each timed run lasts >= 2 ms.
"""

from __future__ import annotations

import argparse
import importlib
import json
import os
import platform
import statistics
import sys
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np

__all__ = ["BENCH_MODULES", "format_table", "main_rows", "register", "run_bench", "sim_bench_cases", "time_case"]

BenchCase = tuple[str, Callable[[], object]]

#: Modules whose ``bench_cases()`` contribute rows, in table order, with the row-name prefixes they own
#: (so that ``--only`` prepares only the modules it needs).
BENCH_MODULES: tuple[tuple[str, tuple[str, ...]], ...] = (
    ("rosebot.sim.bench", ("render.", "physics.", "kinematics.")),
    ("rosebot.sim.dataset", ("plant.", "dataset.")),
    ("rosebot.control.bench", ("control.",)),
    ("rosebot.vision.bench", ("vision.",)),
    ("rosebot.sim.vision_bench", ("vision.reconstruct_rendered",)),
)


def sim_bench_cases() -> list[BenchCase]:
    """Return this issue's rows: render.stereo_pair (720x480), physics.step and kinematics.fk_jacobian."""
    import mujoco
    import pinocchio as pin

    from rosebot.control.robot_model import CUT_SITE, arm_mjcf_path
    from rosebot.sim.render import Renderer
    from rosebot.sim.render_cli import default_plants
    from rosebot.sim.scene import build_scene

    scene = build_scene(default_plants(0))
    renderer = Renderer(scene)

    def stereo_pair() -> object:
        return renderer.stereo(depth=True, segmentation=True)

    def physics_step() -> None:
        mujoco.mj_step(scene.model, scene.data)

    model = pin.buildModelFromMJCF(str(arm_mjcf_path()))
    data = model.createData()
    fid = model.getFrameId(CUT_SITE)
    q = pin.neutral(model)

    def fk_jacobian() -> object:
        pin.forwardKinematics(model, data, q)
        pin.updateFramePlacements(model, data)
        return pin.computeFrameJacobian(model, data, q, fid, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)

    return list(zip(main_rows(), (stereo_pair, physics_step, fk_jacobian), strict=True))


def main_rows() -> tuple[str, ...]:
    """Return the names of this module's rows (the robot/scene issue's stages), without preparing them."""
    return ("render.stereo_pair", "physics.step", "kinematics.fk_jacobian")


def bench_cases() -> list[BenchCase]:
    """Return the sim package's bench rows."""
    return sim_bench_cases()


def time_case(fn: Callable[[], object], runs: int, min_run_s: float = 0.002) -> dict:
    """Return {median_ms, min_ms, max_ms, runs} of ``fn`` per call, batching calls shorter than ``min_run_s``."""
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
    return {"median_ms": statistics.median(samples), "min_ms": min(samples), "max_ms": max(samples), "runs": runs}


def _machine() -> dict:
    import torch

    return {
        "platform": platform.platform(),
        "processor": platform.processor() or platform.machine(),
        "cpu_count": os.cpu_count(),
        "python": sys.version.split()[0],
        "numpy": np.__version__,
        "torch": torch.__version__,
        "torch_threads": torch.get_num_threads(),
        "mujoco_gl": os.environ.get("MUJOCO_GL"),
    }


def run_bench(runs: int = 20, only: str | None = None,
              modules: tuple[tuple[str, tuple[str, ...]], ...] = BENCH_MODULES) -> dict:
    """Return {"stages": [{name, median_ms, min_ms, max_ms, runs}], "machine": {...}} for every bench row."""
    stages = []
    for mod, prefixes in modules:
        if only and not any(p.startswith(only) or only.startswith(p) for p in prefixes):
            continue
        for name, fn in importlib.import_module(mod).bench_cases():
            if only and not name.startswith(only):
                continue
            stages.append({"name": name, **time_case(fn, runs)})
    return {"stages": stages, "machine": _machine()}


def format_table(result: dict) -> str:
    """Return the bench result as a fixed-width text table (milliseconds)."""
    lines = [f"{'stage':<28}{'median ms':>12}{'min ms':>12}{'max ms':>12}{'runs':>7}"]
    for s in result["stages"]:
        lines.append(f"{s['name']:<28}{s['median_ms']:>12.4f}{s['min_ms']:>12.4f}{s['max_ms']:>12.4f}{s['runs']:>7}")
    return "\n".join(lines)


def _cmd_bench(args: argparse.Namespace) -> int:
    result = run_bench(runs=args.runs, only=args.only)
    print(format_table(result))
    if args.json:
        Path(args.json).parent.mkdir(parents=True, exist_ok=True)
        Path(args.json).write_text(json.dumps(result, indent=2))
    return 0


def register(sub: argparse._SubParsersAction) -> None:
    """Return None; add the ``bench`` sub-command to ``sub``."""
    p = sub.add_parser("bench", help="time every pipeline stage and print a table")
    p.add_argument("--json", default=None, help="also write the result as JSON to this file")
    p.add_argument("--runs", type=int, default=20, help="timed runs per stage")
    p.add_argument("--only", default=None, help="only stages whose name starts with this prefix")
    p.set_defaults(func=_cmd_bench)
