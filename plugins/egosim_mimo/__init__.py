"""egosim package: the MIMo-like infant embodiment (`mimo`).

Headless machines render the eye cameras through EGL (software Mesa without a GPU). MuJoCo fixes its GL
backend when it is first imported, so the default is set here, as early as the plugin is known.
"""

import os

if "MUJOCO_GL" not in os.environ and not os.environ.get("DISPLAY"):
    os.environ["MUJOCO_GL"] = "egl"
