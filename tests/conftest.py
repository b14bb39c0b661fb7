"""Shared fixtures: off-screen rendering backend and small scenes with exactly known geometry."""

import os

os.environ.setdefault("MUJOCO_GL", "egl")
