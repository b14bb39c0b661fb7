"""Rule sets (TOML files with parameters), combining and ordering cuts, round trips, the README's example rule."""

from __future__ import annotations

import json
import re
from pathlib import Path

import numpy as np
import pytest

from rosebot.assets import asset_path
from rosebot.pruning import (
    RULES,
    Cut,
    DroppedCut,
    PruningError,
    RuleResult,
    RuleSet,
    RuleSetResult,
    Tool,
    default_rule_set,
    load_rule_set,
    order_cuts,
    run_rule,
    run_rule_set,
)
from rosebot.pruning.bush import Bush, make_cut
from rosebot.sim.world.plant_generator import generate_plant
from rosebot.sim.world.plant_skeleton import Branch, Bud, PlantSkeleton
from rosebot.vision.reconstruction import Branch3D, Reconstruction

TOOL = Tool(0.014)
GREEN = (0.32, 0.45, 0.14, 1.0)
GREY = (0.34, 0.32, 0.30, 1.0)


def _json(d):
    return json.loads(json.dumps(d))


def _br(bid, parent, a, b, r0=0.004, state="healthy", rgba=GREEN, buds=(), n=41):
    pts = np.linspace(np.asarray(a, float), np.asarray(b, float), n)
    return Branch(id=bid, parent=parent, order=0 if parent == 0 else 1, attach_s=0.0, points=pts,
                  radii=np.full(n, r0), state=state, rgba=rgba, buds=tuple(buds))


def _bush():
    """Cane 1 (0.8 m, buds), a dead lateral 2 on it with a dead tip 3, cane 4 (0.4 m), a dead cane 5."""
    buds = [Bud(s=s, position=(0.104, 0, s), direction=(1, 0, 1), facing="outward") for s in (0.3, 0.47)]
    return PlantSkeleton((
        _br(1, 0, (0.1, 0, 0), (0.1, 0, 0.8), buds=buds),
        _br(2, 1, (0.1, 0, 0.3), (0.25, 0, 0.45), r0=0.003, state="dead", rgba=GREY),
        _br(3, 2, (0.175, 0, 0.375), (0.2, 0.05, 0.45), r0=0.002, state="dead", rgba=GREY),
        _br(4, 0, (-0.1, 0, 0), (-0.1, 0, 0.4)),
        _br(5, 0, (0, -0.1, 0), (0, -0.15, 0.3), state="dead", rgba=GREY),
    ))


# -- the format and its errors --------------------------------------------------------------------------------

GOOD = """# a comment
name = "mine"
description = "two rules"

[[rule]]
name = "height_limit"
max_height_m = 0.5

[[rule]]
name = "dead_wood"
include_dry = false
"""


def test_a_rule_set_loads_with_its_parameters_and_round_trips(tmp_path):
    path = tmp_path / "mine.toml"
    path.write_text(GOOD)
    rs = load_rule_set(path)
    assert rs.name == "mine" and rs.description == "two rules" and rs.source == str(path)
    assert rs.rules == (("height_limit", {"max_height_m": 0.5}), ("dead_wood", {"include_dry": False}))
    assert RuleSet.from_dict(_json(rs.to_dict())) == rs
    assert RuleSet.from_toml_text(rs.to_toml_text(), str(path)) == rs
    ints = RuleSet.from_toml_text('name = "i"\n[[rule]]\nname = "height_limit"\nmax_height_m = 1\n')
    assert ints.rules[0][1]["max_height_m"] == 1.0 and isinstance(ints.rules[0][1]["max_height_m"], float)


BAD = [  # (text, line, key, what the message says)
    ('name = "x"\n[[rule]]\nname = "height_limit"\nmax_height_m = 0.5.5\n', 4, "max_height_m", "TOML syntax error"),
    ('name = "x"\n[[rule]\n', 2, None, "TOML syntax error"),
    ('name = "x"\n[[rule]]\nname = "height_limit"\n[[rule]]\nname = "hieght_limit"\n', 5, "name",
     "rule 2: no rule named 'hieght_limit'; rules are balance, clean_cut_points, crossing, dead_wood"),
    ('name = "x"\n[[rule]]\nname = "height_limit"\nmax_hieght_m = 0.5\n', 4, "max_hieght_m",
     "rule 1 (height_limit): no parameter 'max_hieght_m'; its parameters are max_height_m, offset_m"),
    ('name = "x"\n\n[[rule]]\nname = "dead_wood"\n[[rule]]\nname = "height_limit"\nmax_height_m = "high"\n', 7,
     "max_height_m", "rule 2 (height_limit): max_height_m must be a number, got 'high' (str)"),
    ('name = "x"\n[[rule]]\nname = "height_limit"\n# comment\n  max_height_m = -0.5\n', 5, "max_height_m",
     "rule 1 (height_limit): max_height_m must be > 0 (m), got -0.5"),
    ('name = "x"\n[[rule]]\nname = "dead_wood"\ninclude_dry = 1\n', 4, "include_dry",
     "include_dry must be true or false, got 1 (int)"),
    ('name = "x"\n[[rule]]\nname = "keep_strongest_canes"\nn = 2.0\n', 4, "n", "n must be an integer"),
    ('name = "x"\n[[rule]]\nname = "thickness"\nmin_diameter_m = 0.01\nmax_diameter_m = 0.005\n', 5,
     "max_diameter_m", "max_diameter_m must be > min_diameter_m"),
    ('# no name\n[[rule]]\nname = "height_limit"\n', 1, "name", "missing key 'name'"),
    ('name = "x"\n[[rule]]\nname = "dead_wood"\n[[rule]]\nmax_height_m = 0.4\n', 4, "name", "rule 2 has no 'name'"),
    ('name = "x"\n[rule]\nname = "dead_wood"\n', 2, "rule", "must be [[rule]] tables"),
    ('name = "x"\nmerge = 3\n[[rule]]\nname = "dead_wood"\n', 2, "merge", "unknown key 'merge'"),
    ('name = "x"\n', 1, "rule", "no [[rule]] tables"),
    ('name = 3\n[[rule]]\nname = "dead_wood"\n', 1, "name", "name must be a non-empty string"),
]


@pytest.mark.parametrize(("text", "line", "key", "says"), BAD)
def test_a_malformed_rule_set_is_one_error_line_with_file_line_and_key(tmp_path, text, line, key, says):
    path = tmp_path / "bad.toml"
    path.write_text(text)
    with pytest.raises(PruningError) as e:
        load_rule_set(path)
    msg = str(e.value)
    assert "\n" not in msg and msg.startswith(f"{path}:{line}:"), msg
    if key is not None:
        assert msg.startswith(f"{path}:{line}: key {key!r}:"), msg
    assert says in msg, msg


def test_missing_rule_set_file_and_bad_dicts_are_refused(tmp_path):
    with pytest.raises(PruningError, match="does not exist"):
        load_rule_set(tmp_path / "none.toml")
    with pytest.raises(PruningError, match="rule set 'x': rule 1 .height_limit.: max_height_m must be > 0"):
        RuleSet("x", (("height_limit", {"max_height_m": 0.0}),))
    with pytest.raises(PruningError, match="not a rule-set dict"):
        RuleSet.from_dict({"name": "x"})


def test_the_readme_error_example_is_what_a_file_gets(tmp_path):
    readme = (Path(__file__).resolve().parents[1] / "README.md").read_text()
    example = re.search(r"`rules\.toml:7: (key 'max_height_m': [^`]+)`", readme).group(1)
    path = tmp_path / "rules.toml"
    path.write_text('name = "x"\n[[rule]]\nname = "dead_wood"\n\n[[rule]]\nname = "height_limit"\n'
                    'max_height_m = -0.5\n')
    with pytest.raises(PruningError) as e:
        load_rule_set(path)
    assert str(e.value) == f"{path}:7: {example}"


# -- the shipped rule sets ------------------------------------------------------------------------------------

def _check_valid(plant, cuts):
    bush = Bush(plant)
    for c in cuts:
        assert c.diameter_m <= TOOL.max_diameter_m + 1e-12 and 0 < c.s_m < bush.length[c.branch_id]
        assert c.frame == plant.frame


def test_the_shipped_rule_sets_load_and_run_on_generated_plants():
    default = default_rule_set()
    gardener = load_rule_set(asset_path("rules", "gardener.toml"))
    assert default.name == "default" and [r for r, _ in default.rules] == [
        "height_limit", "toward_centre", "thickness", "dry_by_colour"]
    assert gardener.name == "gardener" and [r for r, _ in gardener.rules] == [
        "dead_wood", "crossing", "keep_strongest_canes", "balance", "outward_bud"]
    assert dict(gardener.rules)["keep_strongest_canes"] == {"n": 5}
    total = 0
    for seed in range(10):
        plant = generate_plant(np.random.default_rng(seed))
        for rs in (default, gardener):
            result = run_rule_set(rs, plant, TOOL)
            assert [r.rule for r in result.results] == [r for r, _ in rs.rules]
            assert all(not r.missing_features for r in result.results)
            _check_valid(plant, result.cuts)
            assert len({(c.branch_id, round(c.s_m, 6)) for c in result.cuts}) == len(result.cuts)
            n_rule_cuts = sum(len(r.cuts) for r in result.results)
            assert len(result.cuts) + len(result.dropped) == n_rule_cuts
            total += len(result.cuts)
    assert total > 50


def test_the_gardener_set_on_a_reconstruction_notes_the_missing_state_and_buds():
    plant = _bush()
    ids = {b.id: k for k, b in enumerate(plant.branches)}
    rec = Reconstruction(branches=tuple(
        Branch3D(id=ids[b.id], points=b.points, uv=np.zeros((len(b.points), 2)), width_m=2 * b.radii,
                 width_px=np.full(len(b.points), 4.0),
                 colour=np.tile(np.round(255 * np.asarray(b.rgba[:3])), (len(b.points), 1)).astype(np.uint8),
                 parent=ids.get(b.parent)) for b in plant.branches), frame="world")
    result = run_rule_set(load_rule_set(asset_path("rules", "gardener.toml")), rec, TOOL)
    missing = {r.rule: r.missing_features for r in result.results}
    assert missing["dead_wood"] == ("state",) and missing["outward_bud"] == ("buds",)
    assert ("dead_wood", None, "the plant has no health state (feature 'state'): dead wood not judged; dry_by_colour "
                               "judges it by colour") in result.notes
    assert any(r == "outward_bud" and "feature 'buds'" in t for r, _, t in result.notes)
    paper = run_rule_set(default_rule_set(), rec, TOOL)  # the paper's rules need nothing vision lacks
    assert all(not r.missing_features for r in paper.results)
    assert {c.branch_id for c in paper.cuts if c.rule == "dry_by_colour"} == {ids[2], ids[5]}


def test_outward_bud_in_a_rule_set_moves_the_other_rules_cuts_down_to_an_outward_bud():
    rs = RuleSet.from_toml_text('name = "b"\n[[rule]]\nname = "height_limit"\nmax_height_m = 0.55\n'
                                '[[rule]]\nname = "outward_bud"\ntarget_height_m = 0.9\n')
    result = run_rule_set(rs, _bush(), TOOL)
    c = next(c for c in result.cuts if c.branch_id == 1)
    assert c.rule == "height_limit" and c.s_m == pytest.approx(0.475) and np.allclose(c.point, [0.1, 0, 0.475])
    assert "moved 75 mm down to 5 mm above the outward bud at 0.470 m" in c.reason
    near = RuleSet.from_toml_text('name = "b"\n[[rule]]\nname = "height_limit"\nmax_height_m = 0.55\n'
                                  '[[rule]]\nname = "outward_bud"\ntarget_height_m = 0.9\nmax_shift_m = 0.05\n')
    stays = run_rule_set(near, _bush(), TOOL)
    assert next(c for c in stays.cuts if c.branch_id == 1).s_m == pytest.approx(0.55)
    assert ("outward_bud", 1, "the height_limit cut at 0.550 m along branch 1 has no outward bud within 0.05 m below "
                              "it: left where it is") in stays.notes


# -- combining and ordering -----------------------------------------------------------------------------------

def test_order_cuts_merges_drops_subsumed_cuts_and_goes_high_and_outside_first():
    plant = _bush()
    bush = Bush(plant)
    low_on_1 = make_cut(bush, 1, 0.2, "dead_wood", "low on cane 1")
    near_it = make_cut(bush, 1, 0.22, "height_limit", "2 cm higher")
    high_on_1 = make_cut(bush, 1, 0.6, "height_limit", "high on cane 1")  # above the low cut: subsumed
    lateral = make_cut(bush, 2, 0.05, "crossing", "on 2, which leaves cane 1 at 0.3 m, above the low cut")
    tip = make_cut(bush, 3, 0.02, "thickness", "on 3, which grows on 2")
    cane4 = make_cut(bush, 4, 0.35, "height_limit", "high on cane 4")
    cane5 = make_cut(bush, 5, 0.005, "dead_wood", "base of cane 5")
    ordered, dropped = order_cuts([cane5, tip, high_on_1, lateral, low_on_1, cane4, near_it], plant)
    assert [(c.branch_id, c.s_m) for c in ordered] == [(4, 0.35), (1, 0.2), (5, 0.005)]
    merged = ordered[1]
    assert merged.rule == "dead_wood" and merged.reason == ("low on cane 1 | also height_limit (20 mm higher): "
                                                            "2 cm higher")
    why = {(d.cut.branch_id, d.cut.rule): d for d in dropped}
    assert why[(1, "height_limit")].reason in ("merged into the dead_wood cut on branch 1 (20 mm lower)",
                                               "subsumed by dead_wood on branch 1 (lower on the same branch)")
    assert why[(2, "crossing")].reason == "subsumed by dead_wood on branch 1 (below it)"
    assert why[(3, "thickness")].reason == "subsumed by dead_wood on branch 1 (below it)"
    assert why[(3, "thickness")].by_rule == "dead_wood" and why[(3, "thickness")].by_branch == 1
    assert len(dropped) == 4
    # without the tree only the same branch subsumes
    from dataclasses import dataclass

    @dataclass(frozen=True)
    class NoTree:
        branches: tuple
        frame: str = "plant"
        features: frozenset = frozenset({"colour"})

    _, dropped2 = order_cuts([low_on_1, lateral, tip, high_on_1], NoTree(plant.branches))
    assert [d.cut.branch_id for d in dropped2] == [1]
    with pytest.raises(PruningError, match="frame"):
        order_cuts([Cut(1, [0.1, 0, 0.2], [0, 0, 1], 0.008, "x", "y", "world", 0.2)], plant)


def test_order_puts_outer_then_inner_cuts_at_one_height():
    plant = PlantSkeleton((_br(1, 0, (0.3, 0, 0), (0.3, 0, 0.6)), _br(2, 0, (0.05, 0, 0), (0.05, 0, 0.6)),
                           _br(3, 0, (-0.2, 0, 0), (-0.2, 0, 0.6))))
    bush = Bush(plant)
    cuts = [make_cut(bush, b, 0.4, "height_limit", "r") for b in (2, 3, 1)]
    ordered, dropped = order_cuts(cuts, plant)
    assert [c.branch_id for c in ordered] == [1, 3, 2] and not dropped  # axis at x = 0.05: 0.25, 0.25, 0.0 out


def test_rule_set_result_and_dropped_cut_round_trip():
    result = run_rule_set(load_rule_set(asset_path("rules", "gardener.toml")), generate_plant(
        np.random.default_rng(0)), TOOL)
    assert result.cuts and result.dropped and result.notes
    back = RuleSetResult.from_dict(_json(result.to_dict()))
    assert back.to_dict() == result.to_dict() and back.rule_set == "gardener" and back.frame == "plant"
    d = result.dropped[0]
    assert DroppedCut.from_dict(_json(d.to_dict())).to_dict() == d.to_dict()
    with pytest.raises(PruningError, match="not a rule-set result dict"):
        RuleSetResult.from_dict({"rule_set": "x"})


# -- the README's example rule --------------------------------------------------------------------------------

def test_the_readme_example_rule_runs_alone_and_from_a_rule_set():
    readme = (Path(__file__).resolve().parents[1] / "README.md").read_text()
    section = readme.split("## Pruning rules", 1)[1].split("\n## ", 1)[0]
    code = next(block for block in re.findall(r"```python\n(.*?)```", section, re.S) if "@rule(" in block)
    namespace: dict = {}
    try:
        exec(compile(code, "README.md", "exec"), namespace)  # noqa: S102 - the README's own example
        assert "tip_trim" in RULES and RULES["tip_trim"].defaults == {"length_m": 0.05}
        plant = _bush()
        alone = run_rule("tip_trim", plant, TOOL, length_m=0.08)
        assert isinstance(alone, RuleResult) and {c.branch_id for c in alone.cuts} == {1, 2, 4, 5}
        c1 = next(c for c in alone.cuts if c.branch_id == 1)
        assert c1.s_m == pytest.approx(0.72) and np.allclose(c1.point, [0.1, 0, 0.72]) and c1.rule == "tip_trim"
        rs = RuleSet.from_toml_text('name = "trim"\n[[rule]]\nname = "tip_trim"\nlength_m = 0.08\n')
        result = run_rule_set(rs, plant, TOOL)
        assert sorted((c.branch_id, round(c.s_m, 6)) for c in result.cuts) == sorted(
            (c.branch_id, round(c.s_m, 6)) for c in alone.cuts)
        with pytest.raises(PruningError, match=r"<text>:4: key 'length_m': rule 1 \(tip_trim\): length_m must be > 0"):
            RuleSet.from_toml_text('name = "trim"\n[[rule]]\nname = "tip_trim"\nlength_m = -1.0\n')
    finally:
        RULES.pop("tip_trim", None)
