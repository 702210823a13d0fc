"""Shared test settings.

Hypothesis' per-example deadline measures wall time, which a busy shared CPU inflates;
the properties are what the tests assert, so no deadline.
"""

import os

import numpy as np
import pytest
from hypothesis import settings

from controller.sources.replay import load_actor

os.environ.setdefault("MUJOCO_GL", "egl")  # as the `reactor` command sets it (controller/cli)

settings.register_profile("reactor", deadline=None)
settings.load_profile("reactor")


@pytest.fixture(scope="module")
def clip(tmp_path_factory):
    """The first 60 actor frames of the bundled clip's first take, as an .npz (a session's
    source; test files with clips of their own define their own `clip`)."""
    actor, _ = load_actor("controller/data/demo_actor.h5", ["S001C001P005R019A058"])
    p = tmp_path_factory.mktemp("clip") / "actor.npz"
    np.savez(p, actor=actor[:60])
    return str(p)
