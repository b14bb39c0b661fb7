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


@pytest.mark.parametrize("argv", [
    ["render", "--out", ""],
    ["cut", "--no-video", "--out", ""],
    ["episode", "--oracle-vision", "--out", ""],
    ["evaluate", "--episodes", "1", "--json", ""],
    ["evaluate", "--episodes", "1", "--json", "e.json", "--runs", ""],
    ["rules", "check", "assets/rules/default.toml", "--json", ""],
    ["rules", "check", "assets/rules/default.toml", "--pictures", ""],
    ["bench", "--only", "physics", "--json", ""],
])
def test_an_empty_output_path_is_refused_not_taken_for_the_current_folder(argv, tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    if argv[0] == "rules":
        argv = [argv[0], argv[1], str(Path(__file__).parents[1] / argv[2]), *argv[3:]]
    rc, err = _rc_and_err(argv, capsys)
    assert rc == 2 and "is empty" in err and len(err.strip().splitlines()) == 1, err
    assert not list(tmp_path.iterdir())


def test_a_refused_command_leaves_no_folder_it_made(tmp_path, capsys):
    foreign = tmp_path / "foreign"
    foreign.mkdir()
    (foreign / "mine.txt").write_text("not an evaluation")
    json_out = tmp_path / "new" / "deeper" / "e.json"  # its folders are made by the check, then refused below
    rc, err = _rc_and_err(["evaluate", "--episodes", "1", "--oracle-vision", "--json", str(json_out), "--runs",
                           str(foreign), "--quiet"], capsys)
    assert rc == 2 and "holds no evaluation of its own" in err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["foreign"] and (foreign / "mine.txt").is_file()

    taken = tmp_path / "taken"
    taken.write_text("a file")
    rules = str(Path(__file__).parents[1] / "assets" / "rules" / "default.toml")
    rc, err = _rc_and_err(["rules", "check", rules, "--json", str(tmp_path / "made" / "r.json"), "--pictures",
                           str(taken)], capsys)
    assert rc == 2 and "is a file" in err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["foreign", "taken"]

    kept = tmp_path / "kept"  # a folder that was there before is never removed, even when empty
    kept.mkdir()
    rc, err = _rc_and_err(["evaluate", "--episodes", "1", "--oracle-vision", "--json", str(kept / "e.json"),
                           "--runs", str(foreign), "--quiet"], capsys)
    assert rc == 2 and kept.is_dir()


def test_evaluate_refuses_seeds_past_2_63(tmp_path, capsys):
    last = 2**63 - 1
    rc, err = _rc_and_err(["evaluate", "--episodes", "2", "--seed", str(last), "--oracle-vision", "--json",
                           str(tmp_path / "out" / "e.json")], capsys)
    assert rc == 2 and len(err.strip().splitlines()) == 1 and "2**63 - 1" in err and "at most 1 episodes" in err
    assert not list(tmp_path.iterdir())
    from rosebot.sim.episodes.episode import EpisodeConfig
    from rosebot.sim.episodes.evaluate import evaluate

    with pytest.raises(SimError, match="past the last seed"):
        evaluate(EpisodeConfig(seed=last, oracle_vision=True), 2, tmp_path / "runs", progress=False)
    assert not list(tmp_path.iterdir())


@pytest.mark.parametrize("command", [["check", "assets/rules/default.toml"], ["list"]])
def test_an_import_that_calls_sys_exit_is_one_line_naming_it(command, tmp_path, capsys):
    module = tmp_path / "exits_seven.py"
    module.write_text("import sys\nsys.exit(7)\n")
    if command[0] == "check":
        command = ["check", str(Path(__file__).parents[1] / command[1]), "--json", str(tmp_path / "o" / "r.json")]
    rc, err = _rc_and_err(["rules", *command, "--import", str(module)], capsys)
    assert rc == 2, err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and "--import" in lines[0] and "exits_seven.py" in lines[0] and "sys.exit(7)" in lines[0]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["exits_seven.py"]
    assert "exits_seven" not in sys.modules
