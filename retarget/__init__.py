"""Human pose -> robot joint targets: robot descriptions, IK with mink, hand mapping,
filtering. Imports marrs (the body model) only; no torch."""

import os as _os

# MuJoCo picks its GL backend when first imported: default to headless EGL (as the Makefile
# does) so that offscreen rendering later in the same process works without a display.
_os.environ.setdefault("MUJOCO_GL", "egl")
