"""Compliant wood: the material model, branches as elastic capsule chains against beam theory, a whole bush."""

from dataclasses import replace

import mujoco
import numpy as np
import pytest

from rosebot.sim.errors import SimError
from rosebot.sim.robot.pieces import WOOD_DENSITY
from rosebot.sim.world import wood
from rosebot.sim.world.cable_branch import (
    DEFAULT_METHOD,
    METHODS,
    add_cable,
    cable_breaks,
    cable_centreline,
    cable_strains,
    measure_cantilever,
)
from rosebot.sim.world.compliant_plant import build_compliant_plant, deformed_skeleton, settle
from rosebot.sim.world.plant_generator import generate_plant
from rosebot.sim.world.wood import (
    E_RANGE_PA,
    WoodMaterial,
    break_strain,
    draw_wood,
    second_moment,
    shear_modulus,
    young_modulus,
)


@pytest.mark.parametrize("method", METHODS)
@pytest.mark.parametrize(("diameter", "length"), [(0.003, 0.10), (0.006, 0.20), (0.010, 0.30)])
def test_cantilever_matches_euler_bernoulli(method, diameter, length):
    r = measure_cantilever(diameter, length, method=method, segments=20, seconds=3.0)
    assert r["stable"]
    assert r["residual_speed"] < 1e-6  # settled: a static equilibrium
    assert r["deflection"] == pytest.approx(r["euler_bernoulli"], rel=0.10)


def _cane(spec, length=0.4, radius=0.0015, n=41, method=DEFAULT_METHOD, young=1.0e9):
    pts = np.column_stack([np.zeros(n), np.zeros(n), np.linspace(0.0, length, n)])
    return add_cable(spec, spec.worldbody, np.eye(4), pts, np.full(n, radius), young, young / 14, name="cane",
                     method=method)


@pytest.mark.parametrize("method", METHODS)
def test_two_ms_step_stays_stable_under_a_push(method):
    spec = mujoco.MjSpec()
    spec.option.timestep = 0.002
    cable = _cane(spec, method=method)
    finger = spec.worldbody.add_body(name="finger", mocap=True, pos=[-0.05, 0.0, 0.3])
    finger.add_geom(type=mujoco.mjtGeom.mjGEOM_CAPSULE, size=[0.01, 0.05, 0], quat=[0.7071068, 0.7071068, 0, 0])
    m = spec.compile()
    d = mujoco.MjData(m)
    tip = m.body(cable.bodies[-1]).id
    furthest = 0.0
    for k in range(int(3.0 / 0.002)):  # sweep 0.15 m through the cane at 0.1 m/s, hold, then pull back
        t = k * 0.002
        d.mocap_pos[0, 0] = -0.05 + 0.1 * min(t, 1.5) - 0.2 * max(0.0, t - 2.0)
        mujoco.mj_step(m, d)
        assert np.all(np.isfinite(d.qpos)), f"non-finite state at t = {t:.3f} s"
        furthest = max(furthest, float(d.xpos[tip, 0]))
    assert d.warning[mujoco.mjtWarning.mjWARN_BADQACC].number == 0
    assert furthest > 0.05  # the push really bent the cane
    assert np.linalg.norm(d.cvel[tip, 3:]) < 1.0


def test_readback_equals_the_built_centreline_at_rest_and_follows_a_bend():
    skeleton = generate_plant(np.random.default_rng(3))
    b = max(skeleton.branches, key=lambda x: len(x.points))
    spec = mujoco.MjSpec()
    spec.option.gravity = [0.0, 0.0, 0.0]
    T = np.eye(4)
    T[:3, 3] = [0.1, -0.2, 0.3]
    anchor = spec.worldbody.add_body(name="anchor", pos=T[:3, 3])
    cable = add_cable(spec, anchor, T, b.points + T[:3, 3], b.radii, 2e9, 2e9 / 14, name="b")
    m = spec.compile()
    d = mujoco.MjData(m)
    mujoco.mj_forward(m, d)
    pts, radii = cable_centreline(m, d, cable)
    assert np.abs(pts - (b.points + T[:3, 3])).max() < 1e-4
    assert np.array_equal(radii, b.radii)
    # bend it: segment ends follow the capsules' ends, samples keep their distances within a segment
    d.qpos[:] = 0.05 * np.sin(np.arange(m.nq))
    mujoco.mj_forward(m, d)
    bent, _ = cable_centreline(m, d, cable)
    for j, body in enumerate(cable.bodies):
        g = m.geom(body).id
        half = d.geom_xmat[g].reshape(3, 3)[:, 2] * m.geom_size[g, 1]
        ends = sorted([d.geom_xpos[g] - half, d.geom_xpos[g] + half],  # the capsule's axis ends, base first
                      key=lambda e: np.linalg.norm(e - bent[cable.nodes[j]]))
        assert np.linalg.norm(bent[cable.nodes[j]] - ends[0]) < 1e-9
        assert np.linalg.norm(bent[cable.nodes[j + 1]] - ends[1]) < 1e-9
        i = np.flatnonzero(cable.segment_of == j)
        gaps = np.linalg.norm(bent[i][:, None] - bent[i][None], axis=2)
        assert np.allclose(gaps, np.linalg.norm(pts[i][:, None] - pts[i][None], axis=2), atol=1e-9)
    assert np.linalg.norm(bent[-1] - pts[-1]) > 0.01


def test_strain_is_beam_theory_and_overbending_is_reported():
    spec = mujoco.MjSpec()
    spec.option.gravity = [0.0, 0.0, 0.0]
    n, length, r, E = 41, 0.2, 0.0015, 1.0e9
    pts = np.column_stack([np.linspace(0.0, length, n), np.zeros(n), np.ones(n)])
    cable = add_cable(spec, spec.worldbody, np.eye(4), pts, np.full(n, r), E, E / 14, name="c")
    m = spec.compile()
    d = mujoco.MjData(m)
    mujoco.mj_forward(m, d)
    assert not cable_breaks(m, d, cable) and np.abs(cable_strains(m, d, cable)).max() < 1e-9
    tip = m.body(cable.bodies[-1]).id
    F = 0.02
    for _ in range(2000):
        d.qfrc_applied[:] = 0.0
        point = d.xpos[tip] + d.xmat[tip].reshape(3, 3)[:, 2] * float(np.linalg.norm(pts[-1] - pts[cable.nodes[-2]]))
        mujoco.mj_applyFT(m, d, np.array([0.0, 0.0, -F]), np.zeros(3), point, tip, d.qfrc_applied)
        mujoco.mj_step(m, d)
    mujoco.mj_forward(m, d)
    strain = cable_strains(m, d, cable)
    # at the first interior node, moment F (L - s) over E I, times r (small deflection)
    s1 = float(np.linalg.norm(pts[cable.nodes[1]] - pts[0]))
    assert strain[1] == pytest.approx(F * (length - s1) * r / (E * float(second_moment(r))), rel=0.05)
    assert not cable_breaks(m, d, cable)  # 0.2 % strain: green wood takes 4 %
    assert np.allclose(cable.break_limit, break_strain(E, "healthy"))
    brittle = replace(cable, break_limit=np.full(len(cable.break_limit), strain[1] / 2))
    found = cable_breaks(m, d, brittle)
    assert found and found[0].node == 0 and found[0].strain > found[0].limit  # the root bends most: named first


def test_material_range_age_state_and_determinism():
    lo, hi = E_RANGE_PA
    ages = np.linspace(0.0, 1.0, 11)
    for seed in range(50):
        mat = draw_wood(np.random.default_rng(seed))
        for state in ("healthy", "dry", "dead"):
            e = young_modulus(mat, ages, state)
            assert np.all((e >= lo) & (e <= hi))
            assert np.all(np.diff(e) >= 0)  # old wood is stiffer
        assert young_modulus(mat, [1.0])[0] > 2 * young_modulus(mat, [0.0])[0] * 0.8
    assert draw_wood(np.random.default_rng(7)) == draw_wood(np.random.default_rng(7))
    assert draw_wood(np.random.default_rng(7)) != draw_wood(np.random.default_rng(8))
    e = np.array([1e9, 4e9])
    assert np.allclose(shear_modulus(e), e / wood.E_OVER_G)
    assert break_strain(1e9)[()] == pytest.approx(0.04) and break_strain(1e9, "dead") < break_strain(1e9)
    assert wood.WOOD_DENSITY is WOOD_DENSITY


@pytest.mark.parametrize(("call", "name"), [
    (lambda: draw_wood(5), "rng"),
    (lambda: WoodMaterial(e_young=0.1e9, e_old=3e9), "e_young"),
    (lambda: young_modulus(WoodMaterial(1e9, 3e9), [0.5], "rotten"), "state"),
    (lambda: young_modulus(WoodMaterial(1e9, 3e9), [1.5]), "ages"),
    (lambda: second_moment(-0.001), "radius"),
    (lambda: add_cable(mujoco.MjSpec(), mujoco.MjSpec().worldbody, np.eye(4), np.zeros((1, 3)), [0.001], 1e9, 1e8,
                       name="x"), "points"),
    (lambda: add_cable(mujoco.MjSpec(), mujoco.MjSpec().worldbody, np.eye(4), np.eye(3), [0.001] * 2, 1e9, 1e8,
                       name="x"), "radii"),
    (lambda: add_cable(mujoco.MjSpec(), mujoco.MjSpec().worldbody, np.eye(4), np.eye(3), [0.001] * 3, -1.0, 1e8,
                       name="x"), "young"),
    (lambda: add_cable(mujoco.MjSpec(), mujoco.MjSpec().worldbody, np.eye(4), np.eye(3), [0.001] * 3, 1e9, 1e8,
                       name="x", method="rope"), "method"),
    (lambda: add_cable(mujoco.MjSpec(), mujoco.MjSpec().worldbody, np.eye(4), np.eye(3), [0.001] * 3, 1e9, 1e8,
                       name="x", damping_tau_s=0.0), "damping_tau_s"),
    (lambda: add_cable(mujoco.MjSpec(), mujoco.MjSpec().worldbody, np.eye(3), np.eye(3), [0.001] * 3, 1e9, 1e8,
                       name="x"), "T_parent"),
])
def test_bad_input_is_refused_in_one_line_naming_the_argument(call, name):
    with pytest.raises(SimError) as e:
        call()
    assert name in str(e.value) and "\n" not in str(e.value)


def test_a_generated_bush_is_stable_and_stays_near_its_rest_shape():
    skeleton = generate_plant(np.random.default_rng(0))
    material = draw_wood(np.random.default_rng(0))
    _, m, d, plant = build_compliant_plant(skeleton, material, prestressed=False)
    report = settle(m, d, plant, 2.0)
    assert report.stable, report.reason
    assert report.final_speed < 0.05
    bent = deformed_skeleton(m, d, plant)
    assert bent.ids == skeleton.ids and [b.parent for b in bent.branches] == [b.parent for b in skeleton.branches]
    sag = max(float(np.linalg.norm(a.points - b.points, axis=1).max()) for a, b in
              zip(bent.branches, skeleton.branches, strict=True))
    assert 1e-4 < sag < 0.03  # gravity bends it, by millimetres
    assert len(bent.leaves) == len(skeleton.leaves) and len(bent.flowers) == len(skeleton.flowers)


def test_a_prestressed_bush_stands_in_its_generated_shape():
    skeleton = generate_plant(np.random.default_rng(0))
    _, m, d, plant = build_compliant_plant(skeleton, draw_wood(np.random.default_rng(0)))
    report = settle(m, d, plant, 0.2)
    assert report.stable and not report.breaks
    bent = deformed_skeleton(m, d, plant)
    assert max(float(np.abs(a.points - b.points).max())
               for a, b in zip(bent.branches, skeleton.branches, strict=True)) < 1e-4
