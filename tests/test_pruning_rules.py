"""The pruning rules on hand-drawn bushes whose answer is obvious, on reconstructions, and on generated plants.

Each hand-drawn plant has one thing to prune (a too-tall cane, an inward shoot, a too-thin twig, a dry cane,
a dead cane, two crossing canes, too many canes, a cane with buds, a lopsided bush); the rule's cuts are
checked exactly (branch, point, normal, arc length) and so are the notes where it cuts nothing.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pytest

from rosebot.pruning import RULES, PruningError, Tool, run_rule
from rosebot.pruning.bush import ROOT_CUT_M, Bush, base_s
from rosebot.pruning.rules.dry_by_colour import dry_fraction, looks_dry, rgb_to_hsv
from rosebot.sim.world.plant_generator import generate_plant
from rosebot.sim.world.plant_skeleton import Branch, Bud, PlantSkeleton
from rosebot.vision.reconstruction import Branch3D, Reconstruction

TOOL = Tool(0.014)  # takes 11 mm
GREEN = (0.32, 0.45, 0.14, 1.0)
RED = (0.50, 0.18, 0.10, 1.0)
TAN = (0.52, 0.41, 0.26, 1.0)
GREY = (0.34, 0.32, 0.30, 1.0)


def _line(a, b, n=41):
    return np.linspace(np.asarray(a, float), np.asarray(b, float), n)


def _br(bid, parent, a, b, r0=0.004, r1=None, state="healthy", rgba=GREEN, buds=(), order=None, n=41):
    pts = _line(a, b, n)
    radii = np.linspace(r0, r0 if r1 is None else r1, n)
    return Branch(id=bid, parent=parent, order=order if order is not None else (0 if parent == 0 else 1),
                  attach_s=0.0, points=pts, radii=radii, state=state, rgba=rgba, buds=tuple(buds))


def _plant(*branches):
    return PlantSkeleton(tuple(branches))


@dataclass(frozen=True)
class _Plain:
    """A plant model knowing less: the same branches with only the given features."""

    branches: tuple
    frame: str = "plant"
    features: frozenset = frozenset()


def _reconstruction(plant: PlantSkeleton, lift: float = 0.3) -> Reconstruction:
    """Return ``plant`` as a world-frame vision reconstruction (parents and colour only), ``lift`` m up."""
    ids = {b.id: k for k, b in enumerate(plant.branches)}
    out = []
    for b in plant.branches:
        n = len(b.points)
        out.append(Branch3D(id=ids[b.id], points=b.points + [0.0, 0.0, lift], uv=np.zeros((n, 2)),
                            width_m=2 * b.radii, width_px=np.full(n, 5.0),
                            colour=np.tile(np.round(255 * np.asarray(b.rgba[:3])), (n, 1)).astype(np.uint8),
                            parent=ids.get(b.parent)))
    return Reconstruction(branches=tuple(out), roots=tuple(ids[b.id] for b in plant.branches if b.parent == 0),
                          frame="world")


def _only(result, n=1):
    assert len(result.cuts) == n, (result.cuts, result.notes)
    return result.cuts[0] if n == 1 else result.cuts


def _check_cut_valid(plant, c, tool=TOOL):
    b = {x.id: x for x in plant.branches}[c.branch_id]
    pts = np.asarray(b.points)
    arc = np.concatenate([[0], np.cumsum(np.linalg.norm(np.diff(pts, axis=0), axis=1))])
    assert c.diameter_m <= tool.max_diameter_m + 1e-12
    assert 0 < c.s_m < arc[-1]
    p = np.array([np.interp(c.s_m, arc, pts[:, k]) for k in range(3)])
    assert np.allclose(p, c.point, atol=1e-9)
    k = int(np.clip(np.searchsorted(arc, c.s_m, side="right") - 1, 0, len(pts) - 2))
    t = pts[k + 1] - pts[k]
    assert abs(np.dot(c.normal, t / np.linalg.norm(t))) > 0.999
    assert c.frame == plant.frame
    if c.approach is not None:
        assert abs(np.linalg.norm(c.approach) - 1) < 1e-9 and abs(np.dot(c.approach, c.normal)) < 0.97
    assert c.rule in RULES and c.reason


# -- height_limit ---------------------------------------------------------------------------------------------

def test_height_limit_cuts_the_tall_cane_where_it_crosses_the_height():
    plant = _plant(_br(1, 0, (0.05, 0, 0), (0.05, 0, 0.8)), _br(2, 0, (-0.05, 0, 0), (-0.05, 0, 0.4)))
    c = _only(run_rule("height_limit", plant, TOOL, max_height_m=0.55))
    assert c.branch_id == 1 and np.allclose(c.point, [0.05, 0, 0.55]) and c.s_m == pytest.approx(0.55)
    assert np.allclose(c.normal, [0, 0, 1]) and np.allclose(c.approach, [-1, 0, 0])  # from outside, inward
    assert "0.800" in c.reason and "0.55" in c.reason and c.rule == "height_limit"
    # measured from the plant's lowest point: the same cane 0.3 m up (a world-frame reconstruction) is cut alike
    rec = _reconstruction(plant, lift=0.3)
    c2 = _only(run_rule("height_limit", rec, TOOL, max_height_m=0.55))
    assert np.allclose(c2.point, [0.05, 0, 0.85]) and c2.frame == "world"
    low = run_rule("height_limit", plant, TOOL, max_height_m=0.9)
    assert not low.cuts and low.notes == ((None, "no branch rises above 0.90 m (the plant is 0.800 m tall)"),)


def test_height_limit_says_why_a_thick_tall_cane_is_not_cut_and_skips_what_a_lower_cut_removes():
    thick = _br(1, 0, (0, 0.05, 0), (0, 0.05, 0.8), r0=0.008)
    cane = _br(2, 0, (0, -0.05, 0), (0, -0.05, 0.7))
    side = _br(3, 2, (0, -0.05, 0.6), (0, -0.15, 0.75), r0=0.002)  # grows on cane 2 above its cut
    r = run_rule("height_limit", _plant(thick, cane, side), TOOL, max_height_m=0.5)
    assert [c.branch_id for c in r.cuts] == [2]
    assert r.notes == ((1, "rises to 0.800 m, over the 0.50 m limit, but is 16.0 mm where it crosses it, too thick "
                           "for the 14 mm jaws (they take 11.0 mm): no cut"),)


# -- toward_centre --------------------------------------------------------------------------------------------

def test_toward_centre_cuts_the_inward_shoot_at_its_base():
    cane = _br(1, 0, (0.1, 0, 0), (0.1, 0, 0.6), r0=0.005)
    inward = _br(2, 1, (0.1, 0, 0.3), (-0.05, 0, 0.45), r0=0.003)
    outward = _br(3, 1, (0.1, 0, 0.4), (0.25, 0, 0.5), r0=0.003)
    leaning_cane = _br(4, 0, (-0.1, 0, 0), (0.05, 0.1, 0.5))  # a basal cane: not this rule's business
    plant = _plant(cane, inward, outward, leaning_cane)
    c = _only(run_rule("toward_centre", plant, TOOL))
    d = np.array([-1.0, 0, 1.0]) / np.sqrt(2)
    s = 0.005 + 0.025  # 25 mm out from the parent's surface (radius 5 mm)
    assert c.branch_id == 2 and c.s_m == pytest.approx(s)
    assert np.allclose(c.point, np.array([0.1, 0, 0.3]) + s * d) and np.allclose(c.normal, d)
    assert "0 deg from the way to the axis" in c.reason and "leaves branch 1" in c.reason
    assert abs(np.dot(c.approach, c.normal)) < 1e-9
    tight = run_rule("toward_centre", plant, TOOL, min_lean_deg=50.0)  # it leans 45 deg: upright enough now
    assert not tight.cuts
    plain = _Plain(plant.branches, features=frozenset({"colour"}))
    r = run_rule("toward_centre", plain, TOOL)
    assert not r.cuts and r.missing_features == ("parent",) and "feature 'parent'" in r.notes[0][1]


# -- thickness ------------------------------------------------------------------------------------------------

def test_thickness_cuts_thin_twigs_notes_thick_canes_and_cuts_thick_ones_it_can():
    cane = _br(1, 0, (0.1, 0, 0), (0.1, 0, 0.6), r0=0.009, r1=0.003)
    twig = _br(2, 1, (0.1, 0, 0.3), (0.2, 0, 0.4), r0=0.0012)
    middle = _br(3, 0, (-0.1, 0, 0), (-0.1, 0, 0.5), r0=0.005)
    plant = _plant(cane, twig, middle)
    r = run_rule("thickness", plant, TOOL)
    c = _only(r)
    d = np.array([1.0, 0, 1.0]) / np.sqrt(2)
    s = base_s(Bush(plant), 2, 0.025)  # the parent's radius where the twig leaves it, plus 25 mm
    assert s == pytest.approx(0.006 + 0.025)
    assert c.branch_id == 2 and np.allclose(c.point, np.array([0.1, 0, 0.3]) + s * d) and np.allclose(c.normal, d)
    assert "too thin: at most 2.4 mm" in c.reason and "3.0 mm minimum" in c.reason
    assert r.notes == ((1, "too thick for the 14 mm jaws (they take 11.0 mm): 17.7 mm at its base, over the 15.0 mm "
                           "limit: no cut"),)
    r2 = run_rule("thickness", plant, TOOL, max_diameter_m=0.008)  # cane 3 (10 mm) is too thick but fits the jaws
    assert sorted(c.branch_id for c in r2.cuts) == [2, 3]
    reason = next(c.reason for c in r2.cuts if c.branch_id == 3)
    assert "too thick: 10.0 mm at its base, over the 8.0 mm limit" in reason
    with pytest.raises(PruningError, match="thickness: max_diameter_m must be > min_diameter_m"):
        run_rule("thickness", plant, TOOL, min_diameter_m=0.01, max_diameter_m=0.005)


# -- dry_by_colour --------------------------------------------------------------------------------------------

def _dry_plant():
    healthy = _br(1, 0, (0.1, 0, 0), (0.1, 0, 0.6), r0=0.005, rgba=GREEN)
    red = _br(2, 0, (-0.1, 0, 0), (-0.1, 0, 0.5), r0=0.005, rgba=RED)
    dry = _br(3, 0, (0, 0.1, 0), (0, 0.1, 0.5), r0=0.005, state="dry", rgba=TAN)
    dead_lateral = _br(4, 1, (0.1, 0, 0.3), (0.2, 0, 0.4), r0=0.003, state="dead", rgba=GREY)
    dead_tip = _br(5, 4, (0.15, 0, 0.35), (0.2, 0, 0.45), r0=0.002, state="dead", rgba=GREY)  # goes with 4
    return _plant(healthy, red, dry, dead_lateral, dead_tip)


def test_dry_by_colour_cuts_tan_and_grey_wood_above_healthy_wood():
    plant = _dry_plant()
    r = run_rule("dry_by_colour", plant, TOOL)
    cuts = {c.branch_id: c for c in r.cuts}
    assert sorted(cuts) == [3, 4] and not r.notes
    assert np.allclose(cuts[3].point, [0, 0.1, ROOT_CUT_M]) and np.allclose(cuts[3].normal, [0, 0, 1])
    assert "at its base" in cuts[3].reason and "saturation 0.50" in cuts[3].reason
    d = np.array([1.0, 0, 1.0]) / np.sqrt(2)
    assert np.allclose(cuts[4].point, np.array([0.1, 0, 0.3]) + (0.005 + 0.025) * d)
    assert "just above where it leaves branch 1" in cuts[4].reason
    # only colour is needed: the same on a world-frame reconstruction (colours as 0..255 bytes)
    rec = run_rule("dry_by_colour", _reconstruction(plant), TOOL)
    assert len(rec.cuts) == 2 and not rec.missing_features
    hsv = rgb_to_hsv(np.array([[1.0, 0, 0], [0, 1.0, 0], [0.5, 0.5, 0.5]]))
    assert np.allclose(hsv, [[0, 1, 1], [120, 1, 1], [0, 0, 0.5]])
    assert list(looks_dry(np.array([GREEN[:3], RED[:3], TAN[:3], GREY[:3], (0.1, 0.2, 0.6)]))) == [
        False, False, True, True, True]  # blue is no bark colour


def test_dry_by_colour_agrees_with_the_ground_truth_state_of_generated_plants():
    found = bad = flagged = healthy = removed = 0
    for seed in range(30):
        plant = generate_plant(np.random.default_rng(7000 + seed))
        fr = dry_fraction(plant)
        for b in plant.branches:
            if b.state == "healthy":
                healthy += 1
                flagged += fr[b.id] >= 0.5
            else:
                bad += 1
                found += fr[b.id] >= 0.5
        if seed < 10:  # and the rule removes every dry-looking branch, or says why not
            r = run_rule("dry_by_colour", plant, TOOL)
            cut_s = {}
            for c in r.cuts:
                cut_s[c.branch_id] = min(cut_s.get(c.branch_id, np.inf), c.s_m)
            noted = {b for b, _ in r.notes}
            for b in plant.branches:
                if fr[b.id] < 0.5:
                    continue
                chain, x = [b.id], b
                while x.parent in plant.ids:
                    chain.append(x.parent)
                    x = plant.branch(x.parent)
                assert b.id in cut_s or b.id in noted or any(a in cut_s for a in chain[1:]), b.id
                removed += 1
            for c in r.cuts:
                _check_cut_valid(plant, c)
    recall, false_rate = found / bad, flagged / healthy
    print(f"\ndry_by_colour on 30 generated plants: {found}/{bad} dry or dead branches found ({recall:.3f}), "
          f"{flagged}/{healthy} healthy ones flagged ({false_rate:.3f}); {removed} removed or noted in 10 plants")
    assert bad > 50 and recall >= 0.9 and false_rate <= 0.05


# -- dead_wood ------------------------------------------------------------------------------------------------

def test_dead_wood_cuts_the_dead_cane_at_its_base_and_dead_laterals_above_healthy_wood():
    healthy = _br(1, 0, (0.1, 0, 0), (0.1, 0, 0.6), r0=0.005)
    dead_cane = _br(2, 0, (-0.1, 0, 0), (-0.1, 0, 0.4), r0=0.004, state="dead", rgba=GREY)
    dead_lateral = _br(3, 1, (0.1, 0, 0.3), (0.2, 0, 0.4), r0=0.003, state="dead", rgba=GREY)
    dead_tip = _br(4, 3, (0.15, 0, 0.35), (0.2, 0, 0.45), r0=0.002, state="dead", rgba=GREY)
    dry = _br(5, 1, (0.1, 0, 0.4), (0.1, 0.1, 0.5), r0=0.003, state="dry", rgba=TAN)
    plant = _plant(healthy, dead_cane, dead_lateral, dead_tip, dry)
    r = run_rule("dead_wood", plant, TOOL)
    cuts = {c.branch_id: c for c in r.cuts}
    assert sorted(cuts) == [2, 3, 5] and not r.notes
    assert np.allclose(cuts[2].point, [-0.1, 0, ROOT_CUT_M]) and np.allclose(cuts[2].approach, [1, 0, 0])
    assert cuts[2].reason == "dead wood: cut back to healthy tissue, at its base (a dead cane)"
    assert cuts[3].reason == "dead wood: cut back to healthy tissue, just above where it leaves branch 1 (healthy)"
    assert sorted(c.branch_id for c in run_rule("dead_wood", plant, TOOL, include_dry=False).cuts) == [2, 3]
    assert run_rule("dead_wood", _plant(healthy), TOOL).notes == ((None, "no branch is dead or dry"),)


def test_dead_wood_climbs_a_thick_dead_cane_to_where_the_jaws_fit():
    healthy = _br(1, 0, (0.1, 0, 0), (0.1, 0, 0.6), r0=0.005)
    thick = _br(2, 0, (-0.1, 0, 0), (-0.1, 0, 0.5), r0=0.007, r1=0.003, state="dead", rgba=GREY, n=51)
    c = _only(run_rule("dead_wood", _plant(healthy, thick), TOOL))
    # radius 7 mm -> 3 mm over 0.5 m: 5.5 mm (11 mm, what the jaws take) at 0.1875 m
    assert c.branch_id == 2 and c.s_m == pytest.approx(0.1875, abs=0.002) and c.diameter_m <= TOOL.max_diameter_m
    assert "too thick for the 14 mm jaws" in c.reason and "higher" in c.reason
    r = run_rule("dead_wood", _plant(healthy, thick), TOOL, max_stub_m=0.1)
    assert not r.cuts and "13.4 mm at its base and too thick for 0.10 m above it" in r.notes[0][1]  # at 4 cm


def test_dead_wood_without_state_notes_and_reports_the_missing_feature():
    r = run_rule("dead_wood", _reconstruction(_dry_plant()), TOOL)
    assert not r.cuts and r.missing_features == ("state",)
    assert r.notes == ((None, "the plant has no health state (feature 'state'): dead wood not judged; dry_by_colour "
                              "judges it by colour"),)


# -- crossing -------------------------------------------------------------------------------------------------

def test_crossing_removes_the_thinner_of_two_crossing_canes_not_canes_sharing_the_crown():
    upright = _br(1, 0, (0.1, 0, 0), (0.1, 0, 0.6), r0=0.005)
    across = _br(2, 0, (-0.1, 0.006, 0), (0.3, 0.006, 0.6), r0=0.003)  # passes the upright at z = 0.3
    crown_a = _br(3, 0, (-0.01, -0.1, 0), (-0.05, -0.2, 0.5), r0=0.005)  # two canes from the same spot
    crown_b = _br(4, 0, (-0.01, -0.1, 0), (0.03, -0.2, 0.5), r0=0.004)
    plant = _plant(upright, across, crown_a, crown_b)
    c = _only(run_rule("crossing", plant, TOOL))
    d = np.array([0.4, 0, 0.6]) / np.linalg.norm([0.4, 0, 0.6])
    assert c.branch_id == 2 and np.allclose(c.point, np.array([-0.1, 0.006, 0]) + ROOT_CUT_M * d)
    assert np.allclose(c.normal, d)
    assert c.reason.startswith("crosses branch 1 (surfaces touching at (0.1") and "6.0 vs 10.0 mm" in c.reason
    apart = _plant(upright, _br(2, 0, (-0.1, 0.03, 0), (0.3, 0.03, 0.6), r0=0.003))  # 22 mm gap
    assert run_rule("crossing", apart, TOOL).notes == ((None, "no two branches cross or rub (surfaces within 5.0 mm)"),)
    assert run_rule("crossing", apart, TOOL, clearance_m=0.025).cuts
    no_tree = run_rule("crossing", _Plain(plant.branches, features=frozenset({"colour"})), TOOL)
    assert [x.branch_id for x in no_tree.cuts] == [2] and no_tree.missing_features == ("parent",)
    assert "feature 'parent'" in no_tree.notes[0][1]


def test_crossing_prefers_the_younger_of_equally_thick_branches():
    cane = _br(1, 0, (0.1, 0, 0), (0.1, 0, 0.6), r0=0.004)
    other = _br(2, 0, (-0.1, 0, 0), (-0.1, 0, 0.6), r0=0.004)
    lateral = _br(3, 2, (-0.1, 0, 0.2), (0.2, 0.004, 0.5), r0=0.004)  # from cane 2 across cane 1
    c = _only(run_rule("crossing", _plant(cane, other, lateral), TOOL))
    assert c.branch_id == 3 and "order 1 vs 0" in c.reason


# -- keep_strongest_canes -------------------------------------------------------------------------------------

def test_keep_strongest_canes_thins_out_all_but_the_n_thickest():
    angles = np.linspace(0, 2 * np.pi, 7, endpoint=False)
    radii = [0.005, 0.0045, 0.004, 0.0035, 0.003, 0.0025, 0.002]
    canes = [_br(k + 1, 0, (0.03 * np.cos(a), 0.03 * np.sin(a), 0), (0.2 * np.cos(a), 0.2 * np.sin(a), 0.5), r0=r)
             for k, (a, r) in enumerate(zip(angles, radii, strict=True))]
    plant = _plant(*canes)
    r = run_rule("keep_strongest_canes", plant, TOOL, n=5)
    assert sorted(c.branch_id for c in r.cuts) == [6, 7] and all(c.s_m == pytest.approx(ROOT_CUT_M) for c in r.cuts)
    assert "basal cane 6 of 7 by thickness (5.0 mm at the base; the 5 kept are 6.0 mm or more)" in r.cuts[0].reason
    many = run_rule("keep_strongest_canes", plant, TOOL, n=10)
    assert not many.cuts and many.notes == ((None, "7 basal canes, at most 10 kept: none thinned out"),)
    with pytest.raises(PruningError, match="keep_strongest_canes: n must be an integer"):
        run_rule("keep_strongest_canes", plant, TOOL, n=2.5)


# -- outward_bud ----------------------------------------------------------------------------------------------

def _bud(s, facing, x=0.1):
    return Bud(s=s, position=(x + (0.004 if facing == "outward" else -0.004), 0, s),
               direction=(1 if facing == "outward" else -1, 0, 1), facing=facing)


def _budded_plant():
    buds = [_bud(0.3, "outward"), _bud(0.4, "inward"), _bud(0.45, "outward"), _bud(0.52, "inward"),
            _bud(0.6, "outward")]
    return _plant(_br(1, 0, (0.1, 0, 0), (0.1, 0, 0.8), buds=buds), _br(2, 0, (-0.1, 0, 0), (-0.1, 0, 0.4)))


def test_outward_bud_heads_back_to_5_mm_above_the_highest_outward_bud_below_the_height():
    plant = _budded_plant()
    c = _only(run_rule("outward_bud", plant, TOOL, target_height_m=0.5))
    assert c.branch_id == 1 and c.s_m == pytest.approx(0.455) and np.allclose(c.point, [0.1, 0, 0.455])
    assert np.allclose(c.normal, [0, 0, 1]) and "outward bud below that height (0.450 m along it" in c.reason
    far = run_rule("outward_bud", plant, TOOL, target_height_m=0.5, max_shift_m=0.02)
    assert not far.cuts and far.notes == ((1, "rises above 0.50 m but has no outward-facing bud within 0.02 m below "
                                              "that height: not headed back"),)
    rec = run_rule("outward_bud", _reconstruction(plant), TOOL)
    assert not rec.cuts and rec.missing_features == ("buds",) and "feature 'buds'" in rec.notes[0][1]


# -- balance --------------------------------------------------------------------------------------------------

def _cane_toward(bid, azimuth_deg, length, r0=0.004):
    a = np.deg2rad(azimuth_deg)
    tip = length * np.array([0.5 * np.cos(a), 0.5 * np.sin(a), np.sqrt(0.75)])  # 30 deg from vertical
    return _br(bid, 0, (0, 0, 0), tip, r0=r0)


def test_balance_removes_the_longest_branches_of_the_heavy_side():
    lopsided = _plant(_cane_toward(1, 0, 0.6), _cane_toward(2, 25, 0.5), _cane_toward(3, -25, 0.4),
                      _cane_toward(4, 180, 0.4))
    r = run_rule("balance", lopsided, TOOL)
    assert [c.branch_id for c in r.cuts] == [1, 2] and all(c.s_m == pytest.approx(ROOT_CUT_M) for c in r.cuts)
    assert "heavy side toward (+1.00, +0.03)" in r.cuts[0].reason and "lopsided" in r.cuts[0].reason
    even = _plant(*(_cane_toward(k + 1, 90 * k, 0.5) for k in range(4)))
    e = run_rule("balance", even, TOOL)
    assert not e.cuts and e.notes[0][0] is None and e.notes[0][1].startswith("balanced:")
    one = run_rule("balance", lopsided, TOOL, max_cuts=1)
    assert [c.branch_id for c in one.cuts] == [1] and "still lopsided after 1 cut branch(es)" in one.notes[-1][1]
    assert run_rule("balance", lopsided, TOOL, measure="volume").cuts


# -- every rule -----------------------------------------------------------------------------------------------

@pytest.mark.parametrize(("name", "params", "match"), [
    ("height_limit", {"max_height_m": -0.1}, "height_limit: max_height_m must be > 0"),
    ("height_limit", {"max_height_m": "high"}, "height_limit: max_height_m must be a number"),
    ("toward_centre", {"max_angle_deg": 120.0}, "toward_centre: max_angle_deg must be > 0 and <= 90"),
    ("thickness", {"min_diameter_m": -1.0}, "thickness: min_diameter_m must be >= 0"),
    ("dry_by_colour", {"min_saturation": 1.5}, "dry_by_colour: min_saturation must be >= 0 and <= 1"),
    ("dry_by_colour", {"hue_min_deg": 50.0, "hue_max_deg": 10.0}, "dry_by_colour: hue_max_deg must be above"),
    ("dead_wood", {"include_dry": "yes"}, "dead_wood: include_dry must be true or false"),
    ("crossing", {"clearance_m": -0.001}, "crossing: clearance_m must be >= 0"),
    ("keep_strongest_canes", {"n": 0}, "keep_strongest_canes: n must be >= 1"),
    ("outward_bud", {"above_m": 0.0}, "outward_bud: above_m must be > 0"),
    ("balance", {"max_ratio": 1.0}, "balance: max_ratio must be > 1"),
    ("balance", {"measure": "mass"}, "balance: measure must be one of 'length', 'volume'"),
    ("height_limit", {"max_hieght_m": 0.5}, "has no parameter 'max_hieght_m'"),
])
def test_rules_refuse_bad_parameters_naming_rule_and_parameter(name, params, match):
    with pytest.raises(PruningError, match=match):
        run_rule(name, _dry_plant(), TOOL, **params)


def test_every_rule_runs_on_a_reconstruction_and_on_generated_plants_with_valid_cuts():
    rec = _reconstruction(_budded_plant())
    names = sorted(set(RULES) - {"clean_cut_points"})
    for name in names:
        r = run_rule(name, rec, TOOL)
        assert set(r.missing_features) <= {"state", "buds"}, name
        for c in r.cuts:
            assert c.frame == "world"
    plants = [generate_plant(np.random.default_rng(seed)) for seed in (3, 11, 42)]
    for plant in plants:
        for name in names:
            r = run_rule(name, plant, TOOL)
            assert not r.missing_features
            for c in r.cuts:
                _check_cut_valid(plant, c)


# -- cut windows ----------------------------------------------------------------------------------------------

def test_removal_cuts_may_move_out_but_not_past_a_shoot_that_would_stay():
    cane = _br(1, 0, (0.1, 0, 0), (0.1, 0, 0.6), r0=0.005)
    inward = _br(2, 1, (0.1, 0, 0.3), (-0.1, 0, 0.5), r0=0.003)
    twig = _br(3, 2, (0.06, 0, 0.34), (0.06, 0.05, 0.4), r0=0.0015)  # 5.7 cm up the inward shoot
    other = _br(4, 0, (-0.1, 0, 0), (-0.1, 0, 0.5))  # a second cane: the bush's axis at x = 0
    c = _only(run_rule("toward_centre", _plant(cane, inward, twig, other), TOOL))
    attach = np.linalg.norm([0.04, 0, 0.04])
    assert c.window_m[0] == 0.0 and c.window_m[1] == pytest.approx(min(0.04, attach - 0.005 - c.s_m), abs=1e-3)
    alone = _only(run_rule("toward_centre", _plant(cane, inward, other), TOOL))
    assert alone.window_m == (0.0, pytest.approx(0.04))


def test_height_cuts_may_move_down_but_not_below_a_shoot_that_stays():
    cane = _br(1, 0, (0.1, 0, 0), (0.1, 0, 0.9), r0=0.004, r1=0.002)
    c = _only(run_rule("height_limit", _plant(cane), TOOL, max_height_m=0.6))
    assert c.window_m == (pytest.approx(-0.04), 0.0)
    shoot = _br(2, 1, (0.1, 0, 0.58), (0.2, 0, 0.62), r0=0.0015)  # leaves the cane 2 cm under the limit
    c2 = next(x for x in run_rule("height_limit", _plant(cane, shoot), TOOL, max_height_m=0.6).cuts if x.branch_id == 1)
    assert c2.window_m[0] == pytest.approx(-(0.02 - 0.005), abs=1e-3)


def test_cut_window_is_checked_and_survives_json():
    from rosebot.pruning import Cut

    c = Cut(1, [0, 0, 0.3], [0, 0, 1], 0.004, "r", "why", "plant", 0.3, None, (-0.02, 0.01))
    assert Cut.from_dict(c.to_dict()).window_m == (-0.02, 0.01)
    with pytest.raises(PruningError, match="window_m"):
        Cut(1, [0, 0, 0.3], [0, 0, 1], 0.004, "r", "why", "plant", 0.3, None, (0.01, 0.02))
