"""EMFANT-style musculoskeletal infant embodiment (MuJoCo). The manifest is in `manifest.py`."""

import os

# Headless eye rendering: MuJoCo picks its OpenGL backend when it is first imported, so say EGL before that.
os.environ.setdefault("MUJOCO_GL", "egl")
