"""Suite-wide setup. MuJoCo fixes its OpenGL backend at first import, so headless EGL is chosen before any
test module imports it (an explicit MUJOCO_GL in the environment wins)."""

import os

os.environ.setdefault("MUJOCO_GL", "egl")
