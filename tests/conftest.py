"""Shared fixtures: off-screen rendering backend and small scenes with exactly known geometry."""

import os

# rosebot.sim leaves MUJOCO_GL as it finds it (off-screen rendering defaults to EGL where it starts); the suite
# names EGL for itself and for the commands it runs in subprocesses, unless another backend is set.
os.environ.setdefault("MUJOCO_GL", "egl")
