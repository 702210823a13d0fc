"""Shared test settings.

Hypothesis' per-example deadline measures wall time, which a busy shared CPU inflates;
the properties are what the tests assert, so no deadline.
"""

import os

from hypothesis import settings

os.environ.setdefault("MUJOCO_GL", "egl")  # as the `reactor` command sets it (controller/cli)

settings.register_profile("reactor", deadline=None)
settings.load_profile("reactor")
