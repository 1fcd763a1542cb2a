"""Headless rendering for the eye cameras: MuJoCo picks its OpenGL backend when first imported."""

import os

os.environ.setdefault("MUJOCO_GL", "egl")
