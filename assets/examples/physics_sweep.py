"""Is the cutting physics stable over many bushes? ``rosebot cut``'s run on each seed, every physics step watched.

    MUJOCO_GL=egl python assets/examples/physics_sweep.py                 # 22 seeds x 3 cuts: ~8 min on 2 busy cores
    MUJOCO_GL=egl python assets/examples/physics_sweep.py --seeds 0,4 --cuts 1 --json sweep.json

For each seed, the ground-truth cutting run (:func:`rosebot.sim.episodes.ground_truth_cuts.run_cuts`, no video)
cuts ``--cuts`` branches while a step hook logs the simulated time after every physics step. A seed passes when
MuJoCo warned of no instability (``physics_instabilities`` 0, no cut failed for ``physics``) and simulated time
only ever moved forward by one timestep (2 ms). It prints a row a seed (season, cuts attempted, physics steps,
wall time) and exits 1 if any seed failed or fewer than ``--min-cuts`` cuts were executed in all (60 by default
for the 22 seeds: a sweep that cut little says little). ``rosebot cut`` always runs in the garden environment;
the seeds differ in the bush (its season, size, branches) and the neighbours. ``tests/test_physics.py`` runs
:func:`watched_run` on one seed of each season (winter 7, spring 9, summer 22, autumn 20) and checks
:func:`problems_of`; this script is the whole sweep.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

import numpy as np

__all__ = ["STABLE_SEEDS", "check_seed", "main", "problems_of", "watched_run"]

#: Seeds whose three cuts are all plannable from the fixed stand-off (the others' bushes block the arm).
STABLE_SEEDS = (0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 11, 12, 13, 15, 16, 17, 18, 20, 21, 22, 23, 25)
#: The physics timestep every step must advance by (s).
DT_S = 0.002


def watched_run(seed: int, cuts: int):
    """Return (EpisodeReport, sim times in s after every physics step) of ``rosebot cut --seed SEED --cuts CUTS``.

    Runs the cutting run in-process without video, with a step hook on every executed plan that records
    ``data.time``; simulated time runs on across the plans of one run.
    """
    import rosebot.sim.episodes.ground_truth_cuts as gt
    from rosebot.sim.episodes.ground_truth_cuts import CutRunConfig, run_cuts

    times: list[float] = []
    real = gt.execute_plan

    def timed(scene, plan, robot, hooks=(), **kw):
        return real(scene, plan, robot, [*hooks, lambda s, t: times.append(float(s.data.time))], **kw)

    gt.execute_plan = timed
    try:
        report = run_cuts(CutRunConfig(seed=seed, cuts=cuts, video=False), None, log=lambda *a: None)
    finally:
        gt.execute_plan = real
    return report, np.asarray(times)


def problems_of(report, times: np.ndarray) -> list[str]:
    """Return what was unstable in a watched run (empty: none): MuJoCo's warnings, physics failures, time steps."""
    problems = []
    if report.summary.physics_instabilities:
        problems.append(f"{report.summary.physics_instabilities} physics instabilities: {report.problems}")
    problems += [f"cut {i} failed for physics" for i, c in enumerate(report.cuts) if c.failure_kind == "physics"]
    dt = np.diff(times)
    bad = np.flatnonzero(~np.isclose(dt, DT_S) | (dt <= 0))
    if len(bad):
        problems.append(f"sim time stepped by {dt[bad[0]]:.6g} s after step {bad[0] + 1} ({len(bad)} bad steps)")
    return problems


def check_seed(seed: int, cuts: int) -> dict:
    """Return one seed's row: season, cuts attempted, physics steps, the problems found (empty: stable), wall (s)."""
    from rosebot.sim.seeds import run_seeds
    from rosebot.sim.world.plant_generator import generate_plant

    t0 = time.perf_counter()
    report, times = watched_run(seed, cuts)
    return {"seed": seed, "season": generate_plant(run_seeds(seed).rng("plant")).params["season"],
            "cuts_attempted": int(report.summary.cuts_attempted), "physics_steps": len(times),
            "problems": problems_of(report, times), "wall_s": time.perf_counter() - t0}


def main(argv: list[str] | None = None) -> int:
    """Return 0 when every seed asked stayed stable and enough cuts were executed, else 1 (2: bad arguments)."""
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--seeds", default=",".join(map(str, STABLE_SEEDS)), help="comma-separated seeds")
    ap.add_argument("--cuts", type=int, default=3, help="cuts a seed (default 3)")
    ap.add_argument("--min-cuts", type=int, default=None,
                    help="least cuts executed in all (default 60 for the 22 seeds of 3 cuts, else 0)")
    ap.add_argument("--json", type=Path, default=None, help="write the rows here")
    args = ap.parse_args(argv)
    try:
        seeds = [int(s) for s in args.seeds.split(",")]
    except ValueError:
        print(f"error: --seeds must be comma-separated integers, got {args.seeds!r}", file=sys.stderr)
        return 2
    from rosebot.sim.errors import SimError
    from rosebot.sim.seeds import run_seeds

    if args.cuts < 1:
        print(f"error: --cuts must be >= 1, got {args.cuts}", file=sys.stderr)
        return 2
    try:
        for seed in seeds:
            run_seeds(seed)  # validates each seed before any run
    except SimError as e:
        print(f"error: --seeds: {e}", file=sys.stderr)
        return 2
    full = tuple(seeds) == STABLE_SEEDS and args.cuts == 3
    min_cuts = args.min_cuts if args.min_cuts is not None else (60 if full else 0)
    out = {"load_before": os.getloadavg()[0], "cuts": args.cuts, "rows": []}
    for seed in seeds:
        row = check_seed(seed, args.cuts)
        out["rows"].append(row)
        print(f"seed {seed:3d} ({row['season']:>6}): {row['cuts_attempted']} cuts, {row['physics_steps']} physics "
              f"steps, {row['wall_s']:.1f} s: {'; '.join(row['problems']) or 'stable'}", flush=True)
    out["load_after"] = os.getloadavg()[0]
    executed = sum(r["cuts_attempted"] for r in out["rows"])
    failed = [r["seed"] for r in out["rows"] if r["problems"]]
    print(f"{len(seeds) - len(failed)} of {len(seeds)} seeds stable, {executed} cuts executed (at least {min_cuts} "
          f"asked), {sum(r['wall_s'] for r in out['rows']):.0f} s")
    if args.json is not None:
        tmp = args.json.with_name(args.json.name + f".tmp{os.getpid()}")
        tmp.write_text(json.dumps(out, indent=1))
        os.replace(tmp, args.json)
    if failed or executed < min_cuts:
        print(f"error: unstable seeds {failed}" if failed else f"error: only {executed} cuts executed", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
