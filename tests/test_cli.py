"""The ``rosebot`` command line: help lists the commands, render writes its files, bad input exits 2."""

import argparse
import json
import re
from importlib.metadata import version

import numpy as np
import pytest

from rosebot.sim.cli import COMMAND_MODULES, build_parser, main
from rosebot.vision.camera import load_camera_json

#: The commands the README documents.
DOCUMENTED = ("render", "dataset", "plant", "cut", "episode", "evaluate", "localise", "view", "rules", "vision",
              "bench")


def test_help_lists_every_documented_command(capsys):
    with pytest.raises(SystemExit) as e:
        main(["--help"])
    assert e.value.code == 0
    out = capsys.readouterr().out
    listed = re.findall(r"^    (\w+) ", out, flags=re.M)  # one line per command, with its help after it
    assert listed == list(DOCUMENTED)
    assert len(COMMAND_MODULES) == len(DOCUMENTED)


@pytest.mark.parametrize("command", DOCUMENTED)
def test_every_command_has_its_own_help(command, capsys):
    with pytest.raises(SystemExit) as e:
        build_parser().parse_args([command, "--help"])
    assert e.value.code == 0
    assert f"usage: rosebot {command}" in capsys.readouterr().out


def test_render_writes_capture(tmp_path):
    out = tmp_path / "cap"
    assert main(["render", "--seed", "0", "--width", "180", "--height", "120", "--out", str(out)]) == 0
    for name in ("left.png", "right.png", "depth.npy", "seg.png", "camera.json"):
        assert (out / name).is_file(), name
    depth = np.load(out / "depth.npy")
    assert depth.shape == (120, 180) and depth.dtype == np.float32
    cam, T = load_camera_json(out / "camera.json")
    assert (cam.width, cam.height) == (180, 120)
    assert T.shape == (4, 4)
    assert json.loads((out / "summary.json").read_text())["seed"] == 0


def test_unknown_environment_exits_2_naming_choices(tmp_path, capsys):
    assert main(["render", "--env", "moon", "--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert "env" in err and "garden" in err


def test_version_prints_the_installed_version(capsys):
    with pytest.raises(SystemExit) as e:
        main(["--version"])
    assert e.value.code == 0
    assert capsys.readouterr().out == f"rosebot {version('rosebot')}\n"


def _options(parser: argparse.ArgumentParser, path: tuple[str, ...] = ()):
    """Yield (command path, option action) for every option of every (sub-)command of ``parser``."""
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for name, sub in action.choices.items():
                yield from _options(sub, (*path, name))
        elif action.option_strings:
            yield path, action


def test_env_and_season_help_list_their_choices(capsys):
    from rosebot.sim.world.environments import ENVIRONMENTS
    from rosebot.sim.world.plant_generator import SEASONS

    choices = {"--env": list(ENVIRONMENTS), "--envs": list(ENVIRONMENTS), "--season": list(SEASONS)}
    found = {}
    for path, action in _options(build_parser()):
        for option in set(action.option_strings) & set(choices):
            found[(*path, option)] = action.help
            for name in choices[option]:
                assert name in action.help, f"rosebot {' '.join(path)} {option}: help does not list {name!r}"
    commands = {k[0] for k in found}
    assert {"render", "cut", "episode", "evaluate", "view", "dataset", "plant"} <= commands, sorted(found)
    with pytest.raises(SystemExit):  # and as a person reads it
        main(["episode", "--help"])
    shown = " ".join(capsys.readouterr().out.split())
    assert all(name in shown for name in ENVIRONMENTS)
