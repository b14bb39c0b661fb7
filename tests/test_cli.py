"""The ``rosebot`` command line: help lists the commands, render writes its files, bad input exits 2."""

import json

import numpy as np
import pytest

from rosebot.sim.cli import COMMAND_MODULES, build_parser, main
from rosebot.vision.camera import load_camera_json


def test_help_lists_every_command(capsys):
    with pytest.raises(SystemExit):
        main(["--help"])
    out = capsys.readouterr().out
    for cmd in build_parser()._subparsers._group_actions[0].choices:
        assert cmd in out
    assert len(COMMAND_MODULES) >= 2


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
