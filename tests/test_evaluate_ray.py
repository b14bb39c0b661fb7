"""``rosebot evaluate --ray``: the same episodes as Ray tasks give the process pool's results, resumably.

Runs against a real local Ray instance (2 CPUs) started here, not a mock. Ray is an optional extra: the Ray
test skips without it, except where ``CI`` is set (``make test`` installs ``.[dev,ray]``, so there a missing
Ray is a failure, not a silent skip). The test that Ray is optional (import, process pool, the ``--ray``
error) runs with or without it.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys

import pytest

from rosebot.sim.cli import main
from rosebot.sim.episodes.episode import EpisodeConfig
from rosebot.sim.episodes.evaluate import evaluate
from rosebot.sim.errors import SimError

CONFIG = EpisodeConfig(seed=5, oracle_vision=True, max_cuts=1, video=False)


@pytest.fixture(scope="module")
def ray_instance():
    """Return the ``ray`` module connected to a fresh local Ray instance with 2 CPUs, shut down afterwards."""
    if os.environ.get("CI"):
        import ray  # the CI installs the extra: fail here rather than skip
    else:
        ray = pytest.importorskip("ray")
    # Ray starts its workers at nice 15: beside the suite's other worker they would wait minutes for a core.
    old = os.environ.get("RAY_worker_niceness")
    os.environ["RAY_worker_niceness"] = "0"
    try:
        ray.init(address="local", num_cpus=2, include_dashboard=False, logging_level="warning")
        yield ray
        ray.shutdown()
    finally:
        if old is None:
            os.environ.pop("RAY_worker_niceness", None)
        else:
            os.environ["RAY_worker_niceness"] = old


def _without_wall(result: dict) -> dict:
    """Return ``result``'s summary and per-episode rows without wall times or the runs folder's own path."""
    episodes = [{**e, "summary": {k: v for k, v in e["summary"].items() if k != "wall_s"},
                 "folder": e["folder"].rsplit("/", 1)[-1]} for e in result["episodes"]]
    return {"summary": {k: v for k, v in result["summary"].items() if k != "wall_s"}, "episodes": episodes,
            "settings": result["settings"], "seeds": result["seeds"]}


def _report(folder) -> dict:
    d = json.loads((folder / "report.json").read_text())
    d["summary"].pop("wall_s")
    return d


def test_ray_gives_the_process_pools_results_and_resumes(ray_instance, tmp_path):
    pool = evaluate(CONFIG, 2, tmp_path / "pool", workers=2, progress=False)
    on_ray = evaluate(CONFIG, 2, tmp_path / "ray", progress=False, ray_address="auto")
    assert [e["seed"] for e in on_ray["episodes"]] == [5, 6]
    assert _without_wall(on_ray) == _without_wall(pool)
    assert on_ray["summary"]["wall_s"] > 0
    for s in (5, 6):  # the driver wrote the same folders the pool's workers did
        a, b = tmp_path / "pool" / f"seed_{s}", tmp_path / "ray" / f"seed_{s}"
        assert _report(a) == _report(b)
        assert sorted(p.name for p in a.iterdir()) == sorted(p.name for p in b.iterdir())
        assert not list(b.glob("*.part"))

    runs = tmp_path / "ray"
    mtimes = {p: p.stat().st_mtime_ns for p in runs.glob("seed_*/report.json")}
    out = tmp_path / "eval.json"  # the command, on the instance this process is connected to: 2 kept, 1 more run
    assert main(["evaluate", "--episodes", "3", "--seed", "5", "--oracle-vision", "--max-cuts", "1", "--json",
                 str(out), "--runs", str(runs), "--ray", "auto", "--quiet"]) == 0
    result = json.loads(out.read_text())
    assert [e["seed"] for e in result["episodes"]] == [5, 6, 7] and (runs / "seed_7" / "plant.png").is_file()
    assert all(p.stat().st_mtime_ns == t for p, t in mtimes.items())
    with pytest.raises(SimError, match="other settings"):
        evaluate(EpisodeConfig(seed=5, oracle_vision=True, max_cuts=2, video=False), 1, runs, progress=False,
                 ray_address="auto")
    assert ray_instance.is_initialized()  # evaluate leaves a connection it did not make alone


def test_ray_is_optional(tmp_path, monkeypatch, capsys):
    code = ("import importlib.abc, sys\n"
            "class Block(importlib.abc.MetaPathFinder):\n"
            "    def find_spec(self, name, path=None, target=None):\n"
            "        if name == 'ray' or name.startswith('ray.'):\n"
            "            raise ImportError('blocked: ' + name)\n"
            "sys.meta_path.insert(0, Block())\n"
            "import rosebot.sim.cli, rosebot.sim.episodes.evaluate, rosebot.sim.cli.evaluate\n"
            "from rosebot.sim.cli import build_parser\n"
            "build_parser()\n"
            "print('ray' in sys.modules)\n")
    run = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert run.stdout.strip() == "False"

    monkeypatch.setitem(sys.modules, "ray", None)  # as if not installed: ``import ray`` raises ImportError
    out = tmp_path / "eval.json"
    assert main(["evaluate", "--episodes", "1", "--oracle-vision", "--json", str(out), "--ray", "local",
                 "--quiet"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "pip install 'rosebot[ray]'" in err
    assert not list(tmp_path.iterdir())  # refused before making any output
    with pytest.raises(SimError, match=r"rosebot\[ray\]"):
        evaluate(CONFIG, 1, tmp_path / "runs", progress=False, ray_address="local")
    assert not (tmp_path / "runs").exists()
    one = evaluate(CONFIG, 1, tmp_path / "runs", progress=False)  # the process path needs no Ray
    assert one["summary"]["episodes"] == 1


def _free_loopback_port() -> int:
    """Return a TCP port on 127.0.0.1 that nothing listens on (bound, then released)."""
    import socket

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_an_unreachable_ray_address_fails_in_one_line(tmp_path):
    if not os.environ.get("CI"):  # the CI installs the extra: fail there rather than skip
        pytest.importorskip("ray")
    from rosebot.sim.episodes.evaluate import RAY_PROBE_TIMEOUT_S, check_ray_address

    address = f"127.0.0.1:{_free_loopback_port()}"
    for a in (address, f"ray://{address}"):
        with pytest.raises(SimError, match=rf"cannot reach Ray at '{a}': no connection to 127\.0\.0\.1:"):
            check_ray_address(a)
    with pytest.raises(SimError, match="is not HOST:PORT"):
        check_ray_address("127.0.0.1")
    # The command, in a process of its own (not connected to a Ray instance): one line, exit 2, before any output;
    # the timeout is a guard against Ray's minutes of retries, not a timing assertion.
    out = tmp_path / "out" / "e.json"
    run = subprocess.run([sys.executable, "-m", "rosebot.sim.cli", "evaluate", "--episodes", "1", "--oracle-vision",
                          "--json", str(out), "--ray", address, "--quiet"], capture_output=True, text=True,
                         timeout=60 + RAY_PROBE_TIMEOUT_S)
    assert run.returncode == 2, run.stderr
    lines = run.stderr.strip().splitlines()
    assert len(lines) == 1 and "cannot reach Ray" in lines[0] and address in lines[0], run.stderr
    assert not list(tmp_path.iterdir())
