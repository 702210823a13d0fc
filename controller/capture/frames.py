"""Frames to capture from: a camera (V4L2 device N) or a video file, each frame with the
capture clock's time. A video is played at its own rate by default, dropping what the
pipeline cannot keep up with, as a camera would."""

from __future__ import annotations

import os
import time
from collections.abc import Iterator
from pathlib import Path

import numpy as np

from controller.errors import ControllerError


def _cv2():
    os.environ.setdefault("OPENCV_LOG_LEVEL", "ERROR")  # our own one line says what failed
    os.environ.setdefault("OPENCV_FFMPEG_LOGLEVEL", "-8")  # ... and not FFmpeg's ("moov atom not found")
    import cv2

    return cv2


def camera_frames(index: int, width: int = 640, height: int = 480) -> Iterator[tuple[float, np.ndarray]]:
    """(capture time [s, perf_counter], RGB frame) from camera `index`; the device is opened
    here, at once, so an absent or busy camera is said before anything else starts."""
    cv2 = _cv2()
    device = f"/dev/video{index}"
    cap = cv2.VideoCapture(index, cv2.CAP_V4L2)
    if not cap.isOpened():
        cap.release()
        raise ControllerError(f"camera {index}: cannot open {device} (absent, or busy with another "
                              "program)")
    return _camera(cap, index, device, width, height)


def _camera(cap, index: int, device: str, width: int, height: int) -> Iterator[tuple[float, np.ndarray]]:
    cv2 = _cv2()
    try:
        cap.set(cv2.CAP_PROP_FRAME_WIDTH, width)
        cap.set(cv2.CAP_PROP_FRAME_HEIGHT, height)
        misses = 0
        while True:
            ok, bgr = cap.read()
            t = time.perf_counter()
            if not ok:
                misses += 1
                if misses >= 30:
                    raise ControllerError(f"camera {index}: {device} stopped delivering frames")
                continue
            misses = 0
            yield t, cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB)
    finally:
        cap.release()


def video_frames(path: str | Path, pace: bool = True) -> Iterator[tuple[float, np.ndarray]]:
    """(time [s], RGB frame) of a video file (opened at once). With `pace`, on the wall
    clock from the first frame on (perf_counter), frames the consumer was too slow for
    skipped; else every frame, timed by the video's own rate."""
    cv2 = _cv2()
    p = Path(path)
    if not p.exists():
        raise ControllerError(f"video {p}: no such file")
    cap = cv2.VideoCapture(str(p))
    if not cap.isOpened():
        cap.release()
        raise ControllerError(f"video {p}: cannot be opened (not a video, or a codec OpenCV lacks)")
    fps = cap.get(cv2.CAP_PROP_FPS)
    if not np.isfinite(fps) or not 1.0 <= fps <= 1000.0:
        cap.release()
        raise ControllerError(f"video {p}: frame rate {fps!r} is not usable")
    return _video(cap, p, fps, pace)


def _video(cap, p: Path, fps: float, pace: bool) -> Iterator[tuple[float, np.ndarray]]:
    cv2 = _cv2()
    try:
        t0 = time.perf_counter()
        i = 0
        while True:
            if pace:
                due = int((time.perf_counter() - t0) * fps)  # the frame a camera would show now
                while i < due:
                    if not cap.grab():
                        return
                    i += 1
            ok, bgr = cap.read()
            if not ok:
                if i == 0:
                    raise ControllerError(f"video {p}: no frame could be decoded")
                return
            t = t0 + i / fps
            i += 1
            if pace and t > time.perf_counter():
                time.sleep(t - time.perf_counter())
            yield (t if pace else i / fps - 1 / fps), cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB)
    finally:
        cap.release()
