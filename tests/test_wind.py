"""The seeded gusting wind: its statistics, the air it needs, and compliant wood it moves (seed 0's bush)."""

import mujoco
import numpy as np
import pytest

from rosebot.sim.errors import SimError
from rosebot.sim.robot.execution import PhysicsWatch
from rosebot.sim.robot.plant_contact import PlantContactMeter
from rosebot.sim.seeds import run_seeds
from rosebot.sim.world.plant_generator import generate_plant
from rosebot.sim.world.plant_mesh import plant_geometry
from rosebot.sim.world.scene import build_scene
from rosebot.sim.world.wind import GUST_FRACTION, MAX_WIND_MPS, Wind, check_wind, wind_bent


class _Stub:
    """Just what the hook writes to: ``model.opt.wind``."""

    def __init__(self):
        self.model = type("M", (), {"opt": type("O", (), {"wind": np.zeros(3)})()})()


def test_the_wind_gusts_about_its_mean_horizontally_and_repeats_with_its_seed():
    def run(seed):
        w, s, out = Wind(4.0, np.random.default_rng(seed)), _Stub(), []
        for k in range(30000):  # 60 s at 2 ms
            w(s, k * 0.002)
            out.append(s.model.opt.wind.copy())
        return np.array(out), w

    v, w = run(1)
    speed = np.linalg.norm(v, axis=1)
    assert np.all(v[:, 2] == 0.0)
    assert 3.0 < speed.mean() < 5.0  # 60 s is a few dozen gust times: the mean within 25 %
    assert 0.15 < speed.std() / 4.0 < 0.7 and GUST_FRACTION == 0.4
    assert w.max_speed_mps == pytest.approx(speed.max())
    assert np.array_equal(run(1)[0], v) and not np.array_equal(run(2)[0], v)


def test_bad_wind_is_refused_in_one_line():
    with pytest.raises(SimError, match="wind"):
        check_wind(MAX_WIND_MPS + 1)
    with pytest.raises(SimError, match="wind"):
        check_wind(-1.0)
    with pytest.raises(SimError, match="air"):
        build_scene([], air=True)  # rigid wood does not move in a wind
    from rosebot.sim.episodes.episode import EpisodeConfig

    with pytest.raises(SimError, match="wind_mps"):
        EpisodeConfig(wind_mps=3.0)


def test_a_breeze_moves_compliant_twigs_without_instability():
    seeds = run_seeds(0)
    sk = generate_plant(seeds.rng("plant"))
    geo = plant_geometry(sk)
    moved = {}
    for mean in (0.0, 4.0):
        scene = build_scene([geo], seed=seeds.rng("scene"), wood="compliant", skeletons=[sk], air=True)
        assert scene.model.opt.density > 1.0
        meter, watch, wind = PlantContactMeter(scene), PhysicsWatch(scene), Wind(mean, np.random.default_rng(3))
        for _ in range(400):  # 0.8 s
            mujoco.mj_step(scene.model, scene.data)
            wind(scene, scene.data.time)
            meter(scene, scene.data.time)
            assert watch.check_step() is None
        moved[mean] = max(meter.branch_deflections().values())
        assert not watch.wood_breaks
    assert moved[0.0] < 1e-4 and 0.002 < moved[4.0] < 0.1


def test_wind_bent_is_the_bush_as_its_seeded_wind_leaves_it():
    sk = generate_plant(np.random.default_rng(5), season="summer")
    a, shown = wind_bent(sk, 8.0, 1.0, np.random.default_rng(1))
    b, _ = wind_bent(sk, 8.0, 1.0, np.random.default_rng(1))
    assert all(np.array_equal(x.points, y.points) for x, y in zip(a.branches, b.branches, strict=True))
    assert [x.id for x in a.branches] == [x.id for x in sk.branches]
    moved = max(float(np.linalg.norm(x.points - y.points, axis=1).max()) for x, y in zip(a.branches, sk.branches,
                                                                                          strict=True))
    assert moved == shown["max_deflection_m"] > 1e-4 and a.params["wind"] == shown
    assert shown["broken_branches"] == [] and shown["mean_mps"] == 8.0
    _, calm = wind_bent(sk, 0.0, 0.5, np.random.default_rng(1))
    assert calm["max_deflection_m"] < 1e-9  # prestressed: a bush in still air stands as built
    with pytest.raises(SimError, match="seconds"):
        wind_bent(sk, 3.0, 0.0, np.random.default_rng(1))
    with pytest.raises(SimError, match="mean_mps"):
        wind_bent(sk, -1.0, 1.0, np.random.default_rng(1))
