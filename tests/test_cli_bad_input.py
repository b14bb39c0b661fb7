"""Bad input to the simulator's commands: one line naming the option, exit 2, before any work; nothing written."""

import os
import subprocess
import sys
import tempfile
from pathlib import Path

import pytest

from rosebot.sim.cli import main
from rosebot.sim.cli.checks import check_output_dir, check_output_file
from rosebot.sim.errors import SimError

#: A folder nothing can be created in, not even by root (sysfs).
UNWRITABLE = Path("/sys/rosebot-test-out")


@pytest.fixture(autouse=True)
def no_work(monkeypatch):
    """Make every command's long work fail loudly if it starts: each refusal must come before it."""
    import rosebot.sim.bench.registry as registry
    import rosebot.sim.episodes.ground_truth_cuts as cuts
    import rosebot.sim.render.capture as capture

    def started(*a, **k):
        raise AssertionError("the work started before the bad input was refused")

    monkeypatch.setattr(capture, "render_capture", started)
    monkeypatch.setattr(cuts, "run_cuts", started)
    monkeypatch.setattr(registry.BenchGroup, "cases", started)


def _rc_and_err(argv, capsys):
    try:
        rc = main(argv)
    except SystemExit as e:  # argparse's own usage errors
        rc = e.code
    return rc, capsys.readouterr().err


@pytest.mark.parametrize("argv, needle", [
    (["render", "--seed", "-1"], "--seed"),
    (["cut", "--seed", "-3"], "--seed"),
    (["render", "--width", "0", "--height", "10"], "--width"),
    (["render", "--width", "90"], "--width and --height"),
    (["cut", "--cuts", "0"], "--cuts"),
    (["cut", "--fps", "-2"], "--fps"),
    (["cut", "--width", "100"], "multiples of 8"),
    (["cut", "--env", "moon"], "env"),
    (["bench", "--runs", "0"], "--runs"),
    (["bench", "--only", "nosuchstage"], "matches no bench row"),
])
def test_bad_numbers_and_names_exit_2_naming_the_option(argv, needle, tmp_path, capsys):
    rc, err = _rc_and_err([*argv, *(["--out", str(tmp_path / "o")] if argv[0] != "bench" else [])], capsys)
    assert rc == 2
    last = err.strip().splitlines()[-1]  # argparse prints its usage above the one-line error
    assert last.startswith("rosebot ") and "error:" in last and needle in last
    assert "Traceback" not in err
    assert not (tmp_path / "o").exists()


@pytest.mark.parametrize("command", [["render"], ["cut", "--no-video"]])
def test_out_that_is_a_file_is_refused_before_work(command, tmp_path, capsys):
    f = tmp_path / "taken"
    f.write_text("keep me")
    rc, err = _rc_and_err([*command, "--out", str(f)], capsys)
    assert rc == 2 and "is a file" in err and f.read_text() == "keep me"
    rc, err = _rc_and_err([*command, "--out", str(f / "below")], capsys)
    assert rc == 2 and "is a file, not a folder" in err


@pytest.mark.skipif(not Path("/sys").is_dir(), reason="needs sysfs (Linux)")
@pytest.mark.parametrize("command", [["render"], ["cut", "--no-video"], ["bench", "--only", "physics", "--json"]])
def test_out_where_nothing_can_be_written_is_refused_before_work(command, capsys):
    target = str(UNWRITABLE / "x.json") if command[0] == "bench" else str(UNWRITABLE)
    argv = [*command, target] if command[0] == "bench" else [*command, "--out", target]
    rc, err = _rc_and_err(argv, capsys)
    assert rc == 2 and "cannot" in err and "Traceback" not in err


def test_a_read_only_folder_is_found_by_writing_in_it(tmp_path, monkeypatch):
    def refuse(*a, **k):
        raise PermissionError(13, "Permission denied")

    monkeypatch.setattr(tempfile, "mkstemp", refuse)
    with pytest.raises(SimError, match="cannot write in .*Permission denied"):
        check_output_dir(tmp_path)


def test_output_file_checks(tmp_path):
    assert check_output_file(tmp_path / "new" / "a.json", "--json", (".json",)) == tmp_path / "new" / "a.json"
    with pytest.raises(SimError, match="must end in .png"):
        check_output_file(tmp_path / "a.jpgx", "--out", (".png",))
    with pytest.raises(SimError, match="is a folder"):
        check_output_file(tmp_path, "--out")


@pytest.mark.parametrize("backend, needle", [("nosuch", "not an OpenGL backend"), ("osmesa", "MUJOCO_GL")])
def test_a_missing_gl_backend_is_one_line(backend, needle, tmp_path):
    env = {**os.environ, "MUJOCO_GL": backend}
    run = subprocess.run([sys.executable, "-m", "rosebot.sim.cli", "render", "--width", "90", "--height", "60",
                          "--out", str(tmp_path / "r")], capture_output=True, text=True, env=env, timeout=120)
    if backend == "osmesa" and run.returncode == 0:  # this machine has OSMesa: it must then really render
        assert (tmp_path / "r" / "left.png").is_file()
        return
    assert run.returncode == 2, run.stderr
    lines = run.stderr.strip().splitlines()
    assert len(lines) == 1 and needle in lines[0] and "Traceback" not in run.stderr
