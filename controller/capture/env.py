"""Where the capture environment is, and what to say when it is missing."""

from __future__ import annotations

import os
from pathlib import Path

from controller.errors import ControllerError

ROOT = Path(__file__).resolve().parents[2]
ENV_DIR = ROOT / ".venv-capture"
GRAPHS = ("pose+hands", "holistic")  # the landmark graphs (controller.capture.holistic)
HOW = ("the capture environment is not built: run `make capture` (it builds .venv-capture with "
       "mediapipe 0.10.21 and numpy < 2, which the main environment cannot hold)")


def capture_python() -> Path:
    """The capture environment's interpreter ($REACTOR_CAPTURE_PYTHON or .venv-capture)."""
    p = Path(os.environ.get("REACTOR_CAPTURE_PYTHON", ENV_DIR / "bin" / "python"))
    if not p.exists():
        raise ControllerError(f"{HOW} ({p} is missing)")
    return p


def require_mediapipe():
    """The mediapipe module, or an error saying how to get the environment that has it."""
    # MediaPipe's C++ logs (TFLite delegates, feedback tensors) would bury the status lines
    os.environ.setdefault("GLOG_minloglevel", "2")
    os.environ.setdefault("TF_CPP_MIN_LOG_LEVEL", "3")
    try:
        import mediapipe  # noqa: F401
        from mediapipe.python.solutions import holistic
    except ImportError as e:
        raise ControllerError(f"reactor capture runs in the capture environment; {HOW}; then use "
                              f".venv-capture/bin/reactor capture ... ({e})") from None
    return holistic
