"""How far does a wind move a compliant bush? Seed S's bush in still air and in winds of given mean speeds.

    MUJOCO_GL=egl python assets/examples/wind_sweep.py                       # seed 0, 0 / 3 / 6 m/s, 1.5 s each
    MUJOCO_GL=egl python assets/examples/wind_sweep.py --seed 4 --winds 2 4 --seconds 3

For each mean speed the bush of ``rosebot cut --seed S`` is built with compliant wood and air
(:func:`rosebot.sim.world.scene.build_scene` ``air=True``), the seeded gusting wind of
:mod:`rosebot.sim.world.wind` blows for ``--seconds`` of simulated time with every physics step watched, and the
script prints each branch's largest deflection from rest (median and most over the branches, mm), the most
wind speed reached, the cost of a step and the wood bent past breaking. It exits 1 if the physics went unstable.
"""

from __future__ import annotations

import argparse
import sys
import time

import mujoco
import numpy as np

from rosebot.sim.robot.execution import PhysicsWatch
from rosebot.sim.robot.plant_contact import PlantContactMeter
from rosebot.sim.seeds import run_seeds
from rosebot.sim.world.plant_generator import generate_plant
from rosebot.sim.world.plant_mesh import plant_geometry
from rosebot.sim.world.scene import build_scene
from rosebot.sim.world.wind import Wind


def sweep(seed: int, winds: list[float], seconds: float) -> tuple[list[dict], bool]:
    """Return (one row per mean wind speed: deflections in m, speeds in m/s, ms a step, breaks; stable or not)."""
    seeds = run_seeds(seed)
    skeleton = generate_plant(seeds.rng("plant"))
    geometry = plant_geometry(skeleton)
    rows, stable = [], True
    for mean in winds:
        scene = build_scene([geometry], seed=seeds.rng("scene"), wood="compliant", skeletons=[skeleton], air=True)
        meter, watch = PlantContactMeter(scene), PhysicsWatch(scene)
        wind = Wind(mean, seeds.rng("wind"))
        steps = int(round(seconds / scene.model.opt.timestep))
        t0, problem = time.perf_counter(), None
        for _ in range(steps):
            mujoco.mj_step(scene.model, scene.data)
            wind(scene, scene.data.time)
            meter(scene, scene.data.time)
            problem = watch.check_step()
            if problem is not None:
                stable = False
                break
        d = np.array(list(meter.branch_deflections().values()))
        rows.append({"mean_mps": mean, "median_deflection_m": float(np.median(d)), "max_deflection_m": float(d.max()),
                     "max_wind_mps": wind.max_speed_mps, "ms_per_step": 1e3 * (time.perf_counter() - t0) / steps,
                     "breaks": len(watch.wood_breaks), "problem": problem})
    return rows, stable


def main(argv: list[str] | None = None) -> int:
    """Return the exit code: 0 when every run was stable, 1 otherwise; print a row per wind speed."""
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--winds", type=float, nargs="+", default=[0.0, 3.0, 6.0], help="mean wind speeds (m/s)")
    p.add_argument("--seconds", type=float, default=1.5, help="simulated seconds of wind each")
    args = p.parse_args(argv)
    rows, stable = sweep(args.seed, args.winds, args.seconds)
    print(f"seed {args.seed}, {args.seconds:g} s of wind each")
    print(f"{'mean m/s':>9}{'median mm':>11}{'most mm':>9}{'gust m/s':>10}{'ms/step':>9}{'breaks':>8}")
    for r in rows:
        print(f"{r['mean_mps']:9.1f}{1e3 * r['median_deflection_m']:11.2f}{1e3 * r['max_deflection_m']:9.2f}"
              f"{r['max_wind_mps']:10.1f}{r['ms_per_step']:9.2f}{r['breaks']:8d}" + (f"  {r['problem']}" if r['problem']
                                                                                   else ""))
    return 0 if stable else 1


if __name__ == "__main__":
    sys.exit(main())
