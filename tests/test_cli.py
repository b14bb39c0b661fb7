"""The ``rosebot`` command line: help lists the commands, render writes its files, bad input exits 2."""

import json
import re

import numpy as np
import pytest

from rosebot.sim.cli import COMMAND_MODULES, build_parser, main
from rosebot.vision.camera import load_camera_json

#: The commands the README documents.
DOCUMENTED = ("render", "dataset", "plant", "cut", "episode", "evaluate", "rules", "vision", "bench")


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
