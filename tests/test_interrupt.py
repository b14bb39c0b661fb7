"""Runs that never lie when interrupted: Ctrl-C leaves no finished-looking report, resume runs that seed again
and keys on the rule set's content, and the sim-time budget holds during execution.

Real episodes (oracle vision, at most two cuts, no video unless the video is the subject), a real SIGINT sent to
a real ``rosebot episode`` process, and a KeyboardInterrupt raised in-process from an episode observer.
"""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
from dataclasses import replace
from pathlib import Path

import pytest

from rosebot.sim.cli import EXIT_BAD_INPUT, EXIT_INTERRUPTED, main
from rosebot.sim.episodes.episode import EpisodeConfig, run_episode
from rosebot.sim.episodes.evaluate import _run_one, evaluate
from rosebot.sim.episodes.observers import EpisodeObserver
from rosebot.sim.errors import SimError

#: Seed 5 (brick wall): the rules choose two cuts, both made within tolerance with the oracle (6.3 s simulated,
#: then 5.9 s more for the second).
CONFIG = EpisodeConfig(seed=5, oracle_vision=True, max_cuts=2, video=False)


def _without_wall(result: dict) -> dict:
    """Return an evaluation's summary and per-episode rows without wall times or the runs folder's own path."""
    episodes = [{**e, "summary": {k: v for k, v in e["summary"].items() if k != "wall_s"},
                 "folder": Path(e["folder"]).name} for e in result["episodes"]]
    return {"summary": {k: v for k, v in result["summary"].items() if k != "wall_s"}, "episodes": episodes,
            "settings": result["settings"], "seeds": result["seeds"]}


class _CtrlCAfterFirstCut(EpisodeObserver):
    """Raises KeyboardInterrupt (as Ctrl-C does) when the first cut's outcome is known."""

    def __init__(self) -> None:
        self.closed = False

    def outcome(self, cut_index, outcome, sim_time_s) -> None:
        raise KeyboardInterrupt

    def close(self) -> None:
        self.closed = True


def _default_sigint() -> None:
    signal.signal(signal.SIGINT, signal.SIG_DFL)


@pytest.mark.slow
def test_sigint_during_an_episode_leaves_no_report_and_a_closed_video(tmp_path):
    out = tmp_path / "ep"
    env = {**os.environ, "PYTHONUNBUFFERED": "1"}
    # The child gets SIGINT's default disposition, as from a shell: one ignored by whatever ran before in this
    # process would be inherited, and Python then installs no KeyboardInterrupt handler.
    proc = subprocess.Popen([sys.executable, "-m", "rosebot.sim.cli", "episode", "--seed", "5", "--oracle-vision",
                             "--max-cuts", "2", "--out", str(out)], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True, env=env, preexec_fn=_default_sigint)
    lines = []
    try:
        for line in proc.stdout:  # interrupt once it has cut: the report would then have looked sound
            lines.append(line)
            if line.lstrip().startswith("cut 1:"):
                proc.send_signal(signal.SIGINT)
                break
        rest, err = proc.communicate(timeout=300)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert any(x.lstrip().startswith("cut 1:") for x in lines), "".join(lines)
    assert proc.returncode == EXIT_INTERRUPTED, err
    assert err.strip().splitlines() == [f"rosebot episode: interrupted (Ctrl-C): no report.json written in {out}"]
    assert "wrote" not in rest and "cut 2:" not in rest
    assert not (out / "report.json").exists() and not (out / "episode_log.json").exists()
    import imageio.v2 as imageio  # the video so far was closed: a whole mp4 that decodes

    with imageio.get_reader(str(out / "episode.mp4")) as reader:
        frames = sum(1 for _ in reader)
    assert frames > 0


@pytest.mark.slow
def test_an_interrupted_episode_is_run_again_on_resume(tmp_path):
    clean = evaluate(CONFIG, 1, tmp_path / "clean", progress=False)
    assert clean["summary"]["cuts_planned"] == 2  # what the interrupted run would have under-reported

    runs = tmp_path / "resumed"  # the same evaluation, its seed interrupted after the first of its two cuts
    runs.mkdir()
    shutil.copy(tmp_path / "clean" / "evaluation.json", runs / "evaluation.json")
    observer = _CtrlCAfterFirstCut()
    with pytest.raises(KeyboardInterrupt):
        run_episode(CONFIG, runs / "seed_5", log=lambda *a: None, observers=[observer])
    assert observer.closed  # the observers (and the renderers) were closed
    assert not (runs / "seed_5" / "report.json").exists()

    resumed = evaluate(CONFIG, 1, runs, progress=False)
    assert _without_wall(resumed) == _without_wall(clean)
    a, b = (json.loads((p / "seed_5" / "report.json").read_text()) for p in (tmp_path / "clean", runs))
    a["summary"].pop("wall_s"), b["summary"].pop("wall_s")
    assert a == b


def test_a_report_left_in_a_folder_is_removed_when_an_episode_starts_there(tmp_path):
    out = tmp_path / "ep"
    out.mkdir()
    (out / "report.json").write_text('{"ok": true}')  # an earlier run's

    class Stop(EpisodeObserver):
        def phase(self, name, *a, **k) -> None:
            if name != "done":  # Ctrl-C at the first phase, not again while the episode closes
                raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        run_episode(CONFIG, out, log=lambda *a: None, observers=[Stop()])
    assert not (out / "report.json").exists()


def test_resume_keys_on_the_rule_sets_content_not_its_path(tmp_path, capsys):
    from rosebot.assets import asset_path

    rules = tmp_path / "rules.toml"
    rules.write_text(asset_path("rules", "default.toml").read_text())
    config = EpisodeConfig(seed=5, oracle_vision=True, max_cuts=1, video=False, rules=str(rules))
    runs = tmp_path / "runs"
    first = evaluate(config, 1, runs, progress=False)
    report = runs / "seed_5" / "report.json"
    mtime = report.stat().st_mtime_ns
    assert len(first["settings"]["rules_sha256"]) == 64

    moved = tmp_path / "moved.toml"  # the same rules under another path: resumed, nothing run again
    shutil.copy(rules, moved)
    again = evaluate(replace(config, rules=str(moved)), 1, runs, progress=False)
    assert again["summary"] == first["summary"] and report.stat().st_mtime_ns == mtime

    rules.write_text(rules.read_text() + "\n# edited: the thresholds below are new\n")  # the same path, edited
    with pytest.raises(SimError, match=r"other settings \(rules_sha256: '[0-9a-f]+\.\.\. -> '[0-9a-f]+\.\.\.\)"):
        evaluate(config, 1, runs, progress=False)
    out = tmp_path / "e.json"
    assert main(["evaluate", "--episodes", "1", "--seed", "5", "--oracle-vision", "--max-cuts", "1", "--rules",
                 str(rules), "--json", str(out), "--runs", str(runs), "--quiet"]) == EXIT_BAD_INPUT
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "rules_sha256" in err[0] and not out.exists()
    assert report.stat().st_mtime_ns == mtime  # the old results were not reused, nor overwritten

    # Where an episode runs, the rule file must still be the one the evaluation started with.
    task = (replace(config, seed=6).to_dict(), str(runs), 1, first["settings"]["rules_sha256"], False)
    with pytest.raises(SimError, match="changed while the evaluation ran"):
        _run_one(task)
    assert not (runs / "seed_6").exists()


def test_a_truncated_evaluation_json_is_one_line(tmp_path, capsys):
    runs = tmp_path / "runs"
    runs.mkdir()
    (runs / "evaluation.json").write_text('{"env": null, "extra": {}, "fps"')  # cut off
    with pytest.raises(SimError, match="not valid JSON"):
        evaluate(CONFIG, 1, runs, progress=False)
    rc = main(["evaluate", "--episodes", "1", "--oracle-vision", "--json", str(tmp_path / "e.json"),
               "--runs", str(runs), "--quiet"])
    err = capsys.readouterr().err
    assert rc == EXIT_BAD_INPUT and len(err.strip().splitlines()) == 1 and "Traceback" not in err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["runs"]


def test_the_sim_time_budget_holds_during_execution():
    report = run_episode(replace(CONFIG, max_sim_s=8.0), None, log=lambda *a: None)
    first, second = report.cuts
    assert first.attempted and first.within_tolerance
    assert not second.attempted and second.failure_kind == "sim_budget" and "max_sim_s=8 s" in second.failure
    assert report.summary.sim_s <= 8.0  # the second cut's 5.9 s plan was not started at 6.3 s
    assert not report.problems  # no time left is not a physics problem


def test_a_budget_too_small_for_any_plan_starts_none():
    report = run_episode(replace(CONFIG, max_sim_s=0.5), None, log=lambda *a: None)
    assert [c.failure_kind for c in report.cuts] == ["sim_budget"]
    assert report.summary.sim_s == 0.0 and report.summary.cuts_attempted == 0


def _children(pid: int) -> set[int]:
    """Return the pids of ``pid``'s child processes now (Linux /proc)."""
    out = set()
    for task in Path(f"/proc/{pid}/task").glob("*"):
        try:
            out |= {int(x) for x in (task / "children").read_text().split()}
        except OSError:
            pass
    return out


def _ignores_sigint(pid: int) -> bool:
    """Return True when process ``pid`` ignores SIGINT (Linux /proc: its SigIgn mask)."""
    try:
        status = Path(f"/proc/{pid}/status").read_text()
    except OSError:
        return False
    mask = int(status.split("SigIgn:")[1].split()[0], 16)
    return bool(mask & (1 << (signal.SIGINT - 1)))


def _alive(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return False
    return state != "Z"


def _start_evaluation(tmp_path, max_cuts: int = 1) -> tuple[subprocess.Popen, set[int]]:
    """Return (a real ``rosebot evaluate --workers 2`` process into its episodes, its child processes' pids)."""
    import time

    out, runs = tmp_path / "e.json", tmp_path / "runs"
    proc = subprocess.Popen([sys.executable, "-m", "rosebot.sim.cli", "evaluate", "--episodes", "2", "--seed", "5",
                             "--oracle-vision", "--max-cuts", str(max_cuts), "--workers", "2", "--json", str(out),
                             "--runs", str(runs), "--quiet"], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True, env={**os.environ, "PYTHONUNBUFFERED": "1"})
    workers: set[int] = set()
    try:
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline and proc.poll() is None:  # the pool's two workers and its tracker
            workers = _children(proc.pid)
            if len(workers) >= 3:
                break
            time.sleep(0.2)
        assert len(workers) >= 3, "the evaluation never started its worker processes"
        while time.monotonic() < deadline and sum(_ignores_sigint(p) for p in workers) < 2:
            time.sleep(0.2)  # until both pool workers have run their initializer (it ignores Ctrl-C)
        assert sum(_ignores_sigint(p) for p in workers) >= 2, "the pool's workers never started"
        time.sleep(1.0)
    except BaseException:
        proc.kill()
        raise
    return proc, workers


def _outlived(workers: set[int], wait_s: float = 30.0) -> list[int]:
    """Return the workers still alive after waiting up to ``wait_s`` for them to end."""
    import time

    deadline = time.monotonic() + wait_s
    while time.monotonic() < deadline and any(_alive(p) for p in workers):
        time.sleep(0.2)
    return [p for p in workers if _alive(p)]


@pytest.mark.skipif(not Path("/proc/self/task").is_dir(), reason="reads child processes from Linux's /proc")
def test_sigterm_stops_an_evaluation_and_its_workers_and_says_so(tmp_path):
    from rosebot.sim.cli import EXIT_TERMINATED

    proc, workers = _start_evaluation(tmp_path)
    try:
        proc.send_signal(signal.SIGTERM)
        _, err = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == EXIT_TERMINATED, err
    assert err.strip().splitlines()[-1].startswith("rosebot evaluate: interrupted (SIGTERM): the finished episodes")
    assert not (tmp_path / "e.json").exists()
    assert not _outlived(workers), "a worker outlived the evaluation"


@pytest.mark.skipif(not Path("/proc/self/task").is_dir(), reason="reads child processes from Linux's /proc")
def test_workers_end_with_an_evaluation_killed_outright(tmp_path):
    proc, workers = _start_evaluation(tmp_path, max_cuts=4)  # episodes of a minute or more each
    try:
        proc.kill()  # SIGKILL: the driver cannot stop its pool
        proc.wait(timeout=60)  # the driver only: its pipes stay open while any worker holds them
        survivors = _outlived(workers, wait_s=5.0)
    finally:
        for p in workers:  # whatever outlived it is stopped here, not left to run on
            if _alive(p):
                os.kill(p, signal.SIGKILL)
        proc.stdout.close()
        proc.stderr.close()
    # Left alone, a worker would finish its episode before it found its driver gone.
    assert not survivors, "a worker outlived its killed driver"
