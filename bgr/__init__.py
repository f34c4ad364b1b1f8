"""bgr: blind dexterous grasping from joint encoders, composed with any arm, on any engine."""

import os as _os

# MuJoCo picks its OpenGL platform when it is first imported, and other packages (torchrl) import it
# early: default to EGL, which renders offscreen with or without a display (bgr render).
_os.environ.setdefault("MUJOCO_GL", "egl")

__version__ = "0.1.0"
