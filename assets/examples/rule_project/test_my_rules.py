"""Tests of my_rules.py as a rule author writes them: run ``python -m pytest`` in this folder."""

import subprocess
import sys
from pathlib import Path

import my_rules  # noqa: F401  (registers the rule "shorten_canes")
import pytest

from rosebot.pruning.testing import (
    assert_agrees,
    assert_cuts,
    crossing_pair,
    dead_cane,
    inward_shoot,
    like_reconstruction,
    sample_bush,
    tall_cane,
)

HERE = Path(__file__).parent
RULES = HERE / "my_rules.toml"


@pytest.mark.parametrize("seed", range(5))
def test_a_tall_cane_is_shortened_to_two_thirds(seed):
    plant = tall_cane(seed)
    cane = plant.branch(plant.roles["tall"])
    assert_cuts("shorten_canes", plant, expect=[(cane.id, 2 / 3 * cane.length)])


@pytest.mark.parametrize("make", [crossing_pair, dead_cane, inward_shoot])
def test_canes_below_the_limit_are_left_alone(make):
    assert_cuts("shorten_canes", make(seed=1), expect="none")


def test_the_limit_is_a_parameter():
    plant = crossing_pair(seed=2)  # four canes of 0.32-0.47 m
    assert_cuts("shorten_canes", plant, expect=[b.id for b in plant.branches], max_height_m=0.3)


@pytest.mark.parametrize("seed", range(3))
def test_the_rule_set_removes_the_dead_cane_and_shortens_the_tall_one(seed):
    bush = sample_bush(seed)
    tall = bush.branch(bush.roles["tall"])
    assert_cuts(RULES, bush, expect=[*bush.expect("dead"), (tall.id, 2 / 3 * tall.length)])


def test_the_cuts_hold_on_a_reconstruction_like_plant():
    truth = tall_cane(seed=4)
    assert_agrees("shorten_canes", truth, like_reconstruction(truth, seed=4), min_f1=1.0)


def test_rosebot_rules_check_passes_in_oracle_mode(tmp_path):
    run = subprocess.run([sys.executable, "-m", "rosebot.sim.cli", "rules", "check", str(RULES), "--import",
                          str(HERE / "my_rules.py"), "--oracle", "--plants", "2", "--min-f1", "1.0",
                          "--json", str(tmp_path / "check.json")], capture_output=True, text=True)
    assert run.returncode == 0, run.stdout + run.stderr
