"""MediaPipe Holistic (the legacy `solutions` API of mediapipe 0.10.21, whose wheel carries
its models; model_complexity=1 is the one bundled) -> landmark arrays for the fit."""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from controller.capture.env import require_mediapipe
from marrs.mocap.landmarks import N_BODY, N_HAND


class Landmarks(NamedTuple):
    body: np.ndarray | None  # (33, 3) world landmarks [m], camera axes; None: no person
    visibility: np.ndarray | None  # (33,)
    hands: tuple[np.ndarray | None, np.ndarray | None]  # (21, 3) image-normalised (left, right)
    aspect: float  # image width / height


class Landmarker:
    """One Holistic graph; `static=True` treats every image on its own (photographs),
    else it tracks from frame to frame (video)."""

    def __init__(self, static: bool = False, min_detection: float = 0.5, min_tracking: float = 0.5):
        holistic = require_mediapipe()
        self._graph = holistic.Holistic(static_image_mode=static, model_complexity=1,
                                        smooth_landmarks=not static, enable_segmentation=False,
                                        refine_face_landmarks=False,
                                        min_detection_confidence=min_detection,
                                        min_tracking_confidence=min_tracking)

    def __call__(self, rgb: np.ndarray) -> Landmarks:
        """Landmarks of an RGB image (H, W, 3) uint8."""
        if rgb.ndim != 3 or rgb.shape[2] != 3 or rgb.dtype != np.uint8:
            raise ValueError(f"an RGB uint8 image (H, W, 3) is needed, got {rgb.dtype} {rgb.shape}")
        res = self._graph.process(np.ascontiguousarray(rgb))
        aspect = rgb.shape[1] / rgb.shape[0]
        if res.pose_world_landmarks is None:
            return Landmarks(None, None, (None, None), aspect)
        lm = res.pose_world_landmarks.landmark
        body = np.array([[p.x, p.y, p.z] for p in lm], dtype=np.float64)
        vis = np.array([p.visibility for p in lm], dtype=np.float64)
        if body.shape != (N_BODY, 3):
            return Landmarks(None, None, (None, None), aspect)

        def hand(h):
            if h is None:
                return None
            a = np.array([[p.x, p.y, p.z] for p in h.landmark], dtype=np.float64)
            return a if a.shape == (N_HAND, 3) else None

        return Landmarks(body, vis, (hand(res.left_hand_landmarks), hand(res.right_hand_landmarks)),
                         aspect)

    def close(self) -> None:
        self._graph.close()
