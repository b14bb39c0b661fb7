"""rosebot.sim: MuJoCo scenes (arm, cutter, stereo rig, rose bushes), off-screen rendering and episodes."""

import os

# Off-screen rendering: EGL unless the user chose another backend. Must precede `import mujoco`.
os.environ.setdefault("MUJOCO_GL", "egl")
