"""Rule authors' tools: ``rosebot.pruning.testing`` (seeded plants, assert_cuts, assert_agrees) and ``rosebot rules``.

The command's exit codes are tested where they do not hang on today's vision quality: the oracle (the ground
truth moved to the world frame) for agreement, a rule that raises, a rule that depends on the frame, bad input.
One run goes through the vision pipeline (1 plant) to check the plumbing and the error report.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np
import pytest

import rosebot.pruning.registry as registry
from rosebot.assets import asset_path
from rosebot.pruning import PlantModel, PruningError, check_plant, load_rule_set
from rosebot.pruning.testing import (
    ExpectedCut,
    agreement,
    assert_agrees,
    assert_cuts,
    crossing_pair,
    dead_cane,
    inward_shoot,
    like_reconstruction,
    moved,
    run_cuts,
    sample_bush,
    tall_cane,
)
from rosebot.sim.cli import EXIT_INCOMPLETE, main

DEFAULT = str(asset_path("rules", "default.toml"))
GARDENER = str(asset_path("rules", "gardener.toml"))
BUILT_IN = ("height_limit", "toward_centre", "thickness", "dry_by_colour", "dead_wood", "crossing",
            "keep_strongest_canes")
#: Each seeded plant, the built-in rule that finds its feature, and what else may find it.
FEATURE_RULES = [(crossing_pair, "crossing", ()), (inward_shoot, "toward_centre", ()),
                 (dead_cane, "dead_wood", ("dry_by_colour",)), (tall_cane, "height_limit", ())]

WRONG_RULES = '''
from rosebot.pruning import RuleResult, rule
from rosebot.pruning.bush import Bush, make_cut


@rule("{far}")
def far_from_origin(plant, tool, *, reach_m: float = 0.45) -> RuleResult:
    """Cut branches starting beyond x = reach_m in the frame (wrong: the bush need not be at the origin)."""
    bush = Bush(plant)
    cuts = [make_cut(bush, b, 0.5 * bush.length[b], "{far}", "far out along x") for b in bush.ids
            if bush.points[b][0][0] > reach_m and bush.diameter_at(b, 0.5 * bush.length[b]) <= tool.max_diameter_m]
    return RuleResult("{far}", tuple(cuts))


@rule("{boom}")
def boom(plant, tool, *, k: int = 0) -> RuleResult:
    """Divide by zero on any plant with branches (a rule author's bug)."""
    if not plant.branches:
        return RuleResult("{boom}")
    return RuleResult("{boom}", notes=((None, str(len(plant.branches) / k)),))
'''


@pytest.fixture
def clean_registry():
    """Return None; restore the rule registry and the imported rule modules after the test."""
    rules, modules, path = dict(registry.RULES), set(sys.modules), list(sys.path)
    yield
    registry.RULES.clear()
    registry.RULES.update(rules)
    for name in set(sys.modules) - modules:
        if name.startswith(("wrong_rules", "raising_rules", "my_rules")):
            del sys.modules[name]
    sys.path[:] = path


def _wrong(tmp_path: Path, tag: str, rules: list[str]) -> tuple[Path, Path, dict]:
    """Return (rules .py, rule set .toml, names) of the deliberately wrong rules, named after ``tag``."""
    names = {"far": f"far_{tag}", "boom": f"boom_{tag}"}
    py = tmp_path / f"wrong_rules_{tag}.py"
    py.write_text(WRONG_RULES.format(**names))
    toml = tmp_path / f"wrong_{tag}.toml"
    toml.write_text(f'name = "wrong_{tag}"\n' + "".join(f'[[rule]]\nname = "{names.get(r, r)}"\n' for r in rules))
    return py, toml, names


def _run(argv, capsys) -> tuple[int, str, str]:
    try:
        rc = main(argv)
    except SystemExit as e:  # argparse's own usage errors
        rc = e.code
    out = capsys.readouterr()
    return rc, out.out, out.err


# -- rosebot.pruning.testing ------------------------------------------------------------------------------

@pytest.mark.parametrize("seed", range(6))
@pytest.mark.parametrize("make, rule_name, also", FEATURE_RULES, ids=lambda x: getattr(x, "__name__", str(x)))
def test_each_seeded_plant_is_cut_where_its_feature_says_and_nowhere_else(make, rule_name, also, seed):
    plant = make(seed)
    assert isinstance(plant, PlantModel) and check_plant(plant) is plant
    assert plant.features == {"parent", "state", "buds", "colour"} and plant.frame == "plant"
    assert len(plant.expected) == 1
    assert_cuts(rule_name, plant, expect=plant.expected, along_m=0.002)
    for other in BUILT_IN:
        if other != rule_name and other not in also:
            assert_cuts(other, plant, expect="none")


@pytest.mark.parametrize("seed", range(4))
def test_the_sample_bush_has_every_feature_and_the_default_rules_find_theirs(seed):
    bush = sample_bush(seed)
    assert sorted(c.feature for c in bush.expected) == ["crossing", "dead", "inward", "tall"]
    assert_cuts(DEFAULT, bush, expect=bush.expect("tall", "inward", "dead"), along_m=0.002)
    for rule_name, feature in (("crossing", "crossing"), ("toward_centre", "inward"), ("dead_wood", "dead"),
                               ("height_limit", "tall")):
        assert_cuts(rule_name, bush, expect=bush.expect(feature), along_m=0.002)


def test_seeded_plants_are_reproducible_and_vary_with_the_seed():
    a, b, c = tall_cane(3), tall_cane(3), tall_cane(4)
    assert all(np.array_equal(x.points, y.points) for x, y in zip(a.branches, b.branches, strict=True))
    assert not np.allclose(a.branches[0].points[-1], c.branches[0].points[-1])
    with pytest.raises(PruningError, match="seed"):
        tall_cane(-1)


def test_assert_cuts_takes_ids_pairs_expected_cuts_rule_sets_and_paths():
    plant = tall_cane(1)
    tall = plant.roles["tall"]
    s = plant.expected[0].s_m
    for expect in ([tall], tall, [(tall, s + 0.02)], (tall, s), [ExpectedCut(tall, s)], plant.expected):
        assert_cuts("height_limit", plant, expect=expect)
    assert_cuts("height_limit", plant, expect="none", max_height_m=1.5)
    assert_cuts(load_rule_set(DEFAULT), plant, expect=[tall])
    assert_cuts(Path(DEFAULT), plant, expect=[tall])
    with pytest.raises(PruningError, match="for one rule"):
        assert_cuts(DEFAULT, plant, expect=[tall], max_height_m=0.5)


def test_assert_cuts_fails_with_what_was_cut_and_what_was_expected():
    plant = tall_cane(2)
    tall, other = plant.roles["tall"], plant.roles["others"][0]
    with pytest.raises(AssertionError) as e:
        assert_cuts("height_limit", plant, expect="none")
    text = str(e.value)
    assert "rule 'height_limit' on tall_cane(seed=2): cut 1, expected none" in text
    assert f"branch {tall} at s=" in text and "over the 0.55 m limit" in text and "unexpected" in text
    with pytest.raises(AssertionError) as e:
        assert_cuts("height_limit", plant, expect=[(tall, 0.1), other])
    text = str(e.value)
    assert f"branch {tall} at s=0.100 +- 0.030 m  <- missing; the nearest cut on branch {tall} is at s=" in text
    assert f"branch {other} anywhere  <- missing: no cut on that branch" in text
    plant = like_reconstruction(dead_cane(0))  # no health state
    with pytest.raises(AssertionError, match="the rule's notes:\n    plant: the plant has no health state"):
        assert_cuts("dead_wood", plant, expect=[plant.branches[0].id])


def test_assert_agrees_on_a_moved_copy_and_on_a_reconstruction_like_plant():
    bush = sample_bush(5)
    T = np.eye(4)
    T[:3, :3] = [[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]]
    T[:3, 3] = [0.55, -0.1, 0.0]
    world = moved(bush, T, "world")
    got = assert_agrees(GARDENER, bush, world, min_f1=1.0, T_truth_reconstructed=np.linalg.inv(T))
    assert got["f1"] == 1.0 and got["matched"] == got["truth"] > 0
    noisy = like_reconstruction(bush, seed=5)
    assert noisy.features == {"parent", "colour"} and {b.id for b in noisy.branches}.isdisjoint(
        {b.id for b in bush.branches})
    assert assert_agrees(DEFAULT, bush, noisy, min_f1=1.0)["matched"] == 3
    with pytest.raises(AssertionError) as e:  # dead_wood needs the health state, which a reconstruction lacks
        assert_agrees("dead_wood", bush, noisy, min_f1=0.5)
    text = str(e.value)
    assert "F1 0.00 < 0.50" in text and "cut on the ground truth only" in text
    assert f"dead_wood: branch {bush.roles['dead']} at s=0.040 m" in text


def test_the_pure_agreement_is_the_episodes_rule_agreement():
    from rosebot.sim.episodes.plant_models import rule_agreement
    from rosebot.sim.seeds import run_seeds
    from rosebot.sim.world.plant_generator import generate_plant
    from rosebot.sim.world.plant_skeleton import plant_pose

    skeleton = generate_plant(run_seeds(3).rng("plant"))
    T = plant_pose((0.55, 0.0, 0.0), 0.4)
    model = like_reconstruction(moved(skeleton, T, "world"), seed=3, noise_m=0.004)
    chosen = run_cuts(DEFAULT, model)[0]
    truth = run_cuts(DEFAULT, skeleton)[0]
    sim = rule_agreement(chosen, [c.transformed(T, "world") for c in truth], skeleton, T)
    pure = agreement(chosen, truth, skeleton, np.linalg.inv(T))
    assert 0 < sim["matched"] < sim["truth"]
    for key in ("precision", "recall", "f1", "chosen", "truth", "matched"):
        assert pure[key] == pytest.approx(sim[key])
    assert sorted(pure["matches"]) == sorted(sim["matches"])


# -- rosebot rules check --------------------------------------------------------------------------------

def test_the_default_rules_agree_with_themselves_in_oracle_mode(tmp_path, capsys):
    rc, out, err = _run(["rules", "check", DEFAULT, "--oracle", "--plants", "2", "--seed", "3", "--min-f1", "1",
                         "--json", str(tmp_path / "check.json")], capsys)
    assert rc == 0, err
    report = json.loads((tmp_path / "check.json").read_text())
    assert report["ok"] and report["mode"] == "oracle" and report["seeds"] == [3, 4]
    assert report["overall"]["f1"] == 1.0 and report["overall"]["truth"] > 0 and report["errors"] == []
    assert set(report["rules"]) == {"height_limit", "toward_centre", "thickness", "dry_by_colour"}
    assert "(rule set)" in out and "F1 1.00 (min 1.00)" in out and out.rstrip().endswith(f"wrote {tmp_path}/check.json")
    assert not (tmp_path / "check_pictures").exists()  # nothing disagreed: no (empty) picture folder left


def test_a_rule_that_depends_on_the_frame_fails_naming_the_rule_and_the_plant(tmp_path, capsys, clean_registry):
    py, toml, names = _wrong(tmp_path, "frame", ["height_limit", "far"])
    rc, out, err = _run(["rules", "check", str(toml), "--import", str(py), "--oracle", "--plants", "2",
                         "--json", str(tmp_path / "check.json")], capsys)
    assert rc == EXIT_INCOMPLETE
    far = names["far"]
    for k in (0, 1):
        picture = tmp_path / "check_pictures" / f"plant_{k}_seed_{k}.png"
        assert (f"rule '{far}' disagrees on plant {k} (seed {k}): F1 0.00" in err
                and f"picture {picture}" in err), err
        assert picture.stat().st_size > 10_000
    assert "rule 'height_limit' disagrees" not in err
    assert "overall F1" in err.strip().splitlines()[-1] and "FAILED" in out
    report = json.loads((tmp_path / "check.json").read_text())
    assert not report["ok"] and report["rules"]["height_limit"]["f1"] == 1.0
    assert report["rules"][far]["truth"] == 0 and report["rules"][far]["chosen"] > 0


def test_a_rule_that_raises_is_reported_with_its_plant_and_line(tmp_path, capsys, clean_registry):
    py, toml, names = _wrong(tmp_path, "raise", ["boom", "height_limit"])
    line = next(n for n, t in enumerate(py.read_text().splitlines(), 1) if "/ k" in t)
    rc, out, err = _run(["rules", "check", str(toml), "--import", str(py), "--oracle", "--plants", "1", "--seed",
                         "7", "--no-pictures", "--json", str(tmp_path / "check.json")], capsys)
    assert rc == EXIT_INCOMPLETE
    boom = names["boom"]
    for model in ("plant model", "ground truth"):
        assert (f"rule '{boom}' raised on plant 0 (seed 7), on the {model}: ZeroDivisionError: division by zero "
                f"[{py.name}:{line}: return RuleResult(") in err, err
    report = json.loads((tmp_path / "check.json").read_text())
    assert report["overall"]["f1"] == 1.0 and report["rules"][boom]["errors"] == 1  # the others still ran
    assert "raised (see below)" in out and report["pictures"] == []


@pytest.mark.slow
def test_a_vision_run_reports_the_survey_the_rules_and_the_raising_rule(tmp_path, capsys, clean_registry):
    py, toml, names = _wrong(tmp_path, "vision", ["height_limit", "boom", "dry_by_colour"])
    rc, out, err = _run(["rules", "check", str(toml), "--import", str(py), "--plants", "1", "--seed", "2",
                         "--min-f1", "0", "--json", str(tmp_path / "v.json"), "--pictures", str(tmp_path / "pics")],
                        capsys)
    assert rc == EXIT_INCOMPLETE  # the rule that raises; --min-f1 0 passes any agreement
    assert f"rule '{names['boom']}' raised on plant 0 (seed 2), on the plant model: ZeroDivisionError" in err
    report = json.loads((tmp_path / "v.json").read_text())
    row = report["per_plant"][0]
    assert report["mode"] == "vision" and row["env"] == "fence" and row["views"] >= 1
    assert row["model_branches"] > 0 and row["model_features"] == ["colour", "parent"]
    for name in ("height_limit", "dry_by_colour"):
        r = report["rules"][name]
        assert 0.0 <= r["precision"] <= 1.0 and 0.0 <= r["f1"] <= 1.0 and r["truth"] == row["rules"][name]["truth"]
    assert report["overall"] is not None and 0.0 <= report["overall"]["f1"] <= 1.0
    assert all(Path(p).is_file() for p in report["pictures"])
    assert bool(report["pictures"]) == bool(row["disagree"] or row["errors"])


def test_rules_list_shows_the_built_in_and_imported_rules(tmp_path, capsys, clean_registry):
    py, _, names = _wrong(tmp_path, "list", [])
    rc, out, _ = _run(["rules", "list", "--import", str(py)], capsys)
    assert rc == 0
    assert "height_limit: max_height_m=0.55" in out
    assert f"{names['far']}: reach_m=0.45" in out and "wrong: the bush need not be at the origin" in out


@pytest.fixture
def no_work(monkeypatch):
    """Make the check's work fail loudly if it starts: each refusal must come before it."""
    import rosebot.sim.episodes.rules_check as rules_check

    def started(*a, **k):
        raise AssertionError("the work started before the bad input was refused")

    monkeypatch.setattr(rules_check, "check_rules", started)


def _bad_inputs(tmp_path: Path) -> list[tuple[list[str], str]]:
    broken = tmp_path / "broken.toml"
    broken.write_text('name = "x"\n[[rule]]\nname = "height_limit"\nmax_height_m = -0.5\n')
    syntax = tmp_path / "syntax.toml"
    syntax.write_text('name = "x"\n[[rule]\nname = "height_limit"\n')
    unknown = tmp_path / "unknown.toml"
    unknown.write_text('name = "x"\n[[rule]]\nname = "my_own_rule"\n')
    raising = tmp_path / "raising_rules.py"
    raising.write_text("raise RuntimeError('not ready')\n")
    a_file = tmp_path / "a_file.txt"
    a_file.write_text("")
    return [
        ([str(tmp_path / "missing.toml")], "does not exist"),
        ([str(broken)], "broken.toml:4: key 'max_height_m'"),
        ([str(syntax)], "TOML syntax error"),
        ([str(unknown)], "no rule named 'my_own_rule'"),
        ([str(unknown)], "load its module with --import FILE.py"),
        ([DEFAULT, "--plants", "0"], "--plants"),
        ([DEFAULT, "--plants", "two"], "--plants"),
        ([DEFAULT, "--seed", "-1"], "--seed"),
        ([DEFAULT, "--min-f1", "1.5"], "--min-f1"),
        ([DEFAULT, "--min-f1", "-0.1"], "--min-f1"),
        ([DEFAULT, "--min-f1", "nan"], "--min-f1"),
        ([DEFAULT, "--json", str(tmp_path)], "--json"),
        ([DEFAULT, "--json", str(tmp_path / "out.txt")], "must end in .json"),
        ([DEFAULT, "--json", str(a_file / "out.json")], "is a file"),
        ([DEFAULT, "--json", "/sys/rosebot-test-out/check.json"], "--json"),
        ([DEFAULT, "--pictures", str(a_file)], "--pictures"),
        ([DEFAULT, "--import", str(tmp_path / "nope.py")], "no such file"),
        ([DEFAULT, "--import", str(raising)], "RuntimeError: not ready"),
        ([DEFAULT, "--survey-views", "9"], "--survey-views"),
    ]


@pytest.mark.parametrize("case", range(19))
def test_bad_input_is_one_line_and_exit_2_before_any_work(case, tmp_path, capsys, no_work, clean_registry):
    cases = _bad_inputs(tmp_path)
    assert len(cases) == 19
    argv, needle = cases[case]
    rc, out, err = _run(["rules", "check", *argv], capsys)
    assert rc == 2
    last = err.strip().splitlines()[-1]  # argparse prints its usage above its one-line error
    assert last.startswith("rosebot ") and "error:" in last and needle in last, err
    assert "Traceback" not in err and out == ""
    assert not list(tmp_path.glob("*.json")) and not (Path.cwd() / "rules_check_pictures").exists()


def test_the_example_rule_set_is_shipped_and_loads(clean_registry, monkeypatch):
    from rosebot.sim.cli.rules import import_rules

    monkeypatch.setattr(sys, "dont_write_bytecode", True)  # no __pycache__ in the shipped example
    folder = asset_path("examples", "rule_project")
    import_rules(str(folder / "my_rules.py"))
    rs = load_rule_set(folder / "my_rules.toml")
    assert [n for n, _ in rs.rules] == ["dead_wood", "shorten_canes"]
    assert "shorten_canes" in registry.RULES
