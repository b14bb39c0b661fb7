"""Shared fixtures: off-screen rendering backend and small scenes with exactly known geometry."""

import os

# rosebot.sim leaves MUJOCO_GL as it finds it (off-screen rendering defaults to EGL where it starts); the suite
# names EGL for itself and for the commands it runs in subprocesses, unless another backend is set.
os.environ.setdefault("MUJOCO_GL", "egl")


import pytest  # noqa: E402


@pytest.fixture(scope="session", autouse=True)
def _sb3_logs_in_the_session_tmp(tmp_path_factory):
    """Stable-Baselines3 makes a log folder in the system's temp dir for every model (even one that logs
    nothing): keep them in pytest's temp dir, with the commands the suite runs."""
    old = os.environ.get("SB3_LOGDIR")
    os.environ["SB3_LOGDIR"] = str(tmp_path_factory.mktemp("sb3-logs"))
    yield
    if old is None:
        os.environ.pop("SB3_LOGDIR", None)
    else:
        os.environ["SB3_LOGDIR"] = old
