"""MediaPipe landmarks for the fit (the legacy `solutions` API of mediapipe 0.10.21, whose
wheel carries its models; model_complexity=1 is the pose model bundled).

Two graphs give the same landmarks:
- `pose+hands` (the default): MediaPipe Pose (the pose model Holistic runs) on every
  frame, and MediaPipe Hands only on frames where the pose sees a hand (its wrist, index
  and pinky points visible and in the picture); each hand found goes to the side whose
  pose wrist it lies nearest, none further than a hand's length. Holistic's face mesh,
  which the fit does not use, is not run at all (the frame rates of both: docs/inputs.md).
- `holistic`: MediaPipe Holistic (pose, face mesh and the hands from pose-derived crops).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from controller.capture.env import GRAPHS, require_mediapipe
from marrs.mocap.landmarks import BODY, N_BODY, N_HAND

_HAND_POINTS = {s: [BODY[f"{s}_{p}"] for p in ("wrist", "index", "pinky")] for s in ("left", "right")}


class Landmarks(NamedTuple):
    body: np.ndarray | None  # (33, 3) world landmarks [m], camera axes; None: no person
    visibility: np.ndarray | None  # (33,)
    hands: tuple[np.ndarray | None, np.ndarray | None]  # (21, 3) image-normalised (left, right)
    aspect: float  # image width / height


def _array(landmarks, n: int) -> np.ndarray | None:
    a = np.array([(p.x, p.y, p.z) for p in landmarks.landmark], dtype=np.float64)
    return a if a.shape == (n, 3) else None


class Landmarker:
    """One MediaPipe graph (`graph`: one of GRAPHS); `static=True` treats every image on
    its own (photographs), else it tracks from frame to frame (video). `hands_run` counts
    the frames the hand graph ran on."""

    def __init__(self, static: bool = False, graph: str = "pose+hands", min_detection: float = 0.5,
                 min_tracking: float = 0.5, visible: float = 0.5):
        if graph not in GRAPHS:
            raise ValueError(f"landmark graph {graph!r}; graphs are: {', '.join(GRAPHS)}")
        holistic = require_mediapipe()
        from mediapipe.python.solutions import hands, pose

        self.graph, self.visible, self.hands_run = graph, visible, 0
        conf = {"min_detection_confidence": min_detection, "min_tracking_confidence": min_tracking}
        if graph == "holistic":
            self._graph = holistic.Holistic(static_image_mode=static, model_complexity=1,
                                            smooth_landmarks=not static, enable_segmentation=False,
                                            refine_face_landmarks=False, **conf)
            self._hands = None
        else:
            self._graph = pose.Pose(static_image_mode=static, model_complexity=1, smooth_landmarks=not static,
                                    enable_segmentation=False, **conf)
            self._hands = hands.Hands(static_image_mode=static, max_num_hands=2, model_complexity=1, **conf)

    def __call__(self, rgb: np.ndarray) -> Landmarks:
        """Landmarks of an RGB image (H, W, 3) uint8."""
        if rgb.ndim != 3 or rgb.shape[2] != 3 or rgb.dtype != np.uint8:
            raise ValueError(f"an RGB uint8 image (H, W, 3) is needed, got {rgb.dtype} {rgb.shape}")
        rgb = np.ascontiguousarray(rgb)
        res = self._graph.process(rgb)
        aspect = rgb.shape[1] / rgb.shape[0]
        if res.pose_world_landmarks is None:
            return Landmarks(None, None, (None, None), aspect)
        world = res.pose_world_landmarks.landmark
        body = np.array([(p.x, p.y, p.z) for p in world], dtype=np.float64)
        vis = np.array([p.visibility for p in world], dtype=np.float64)
        if body.shape != (N_BODY, 3):
            return Landmarks(None, None, (None, None), aspect)
        if self._hands is None:
            hands = tuple(None if h is None else _array(h, N_HAND)
                          for h in (res.left_hand_landmarks, res.right_hand_landmarks))
        else:
            hands = self._pose_hands(rgb, _array(res.pose_landmarks, N_BODY), vis, aspect)
        return Landmarks(body, vis, hands, aspect)

    def _pose_hands(self, rgb: np.ndarray, image: np.ndarray | None, vis: np.ndarray, aspect: float):
        """The hands the pose sees, through the hand graph, each given to its nearest wrist."""
        if image is None:
            return None, None
        sides = [s for s, idx in _HAND_POINTS.items()
                 if (vis[idx] >= self.visible).all() and ((image[idx, :2] > 0) & (image[idx, :2] < 1)).all()]
        if not sides:
            return None, None
        self.hands_run += 1
        res = self._hands.process(rgb)
        found = [a for a in (_array(h, N_HAND) for h in (res.multi_hand_landmarks or [])) if a is not None]
        out: dict[str, np.ndarray] = {}
        scale = np.array([aspect, 1.0])
        for h in found:
            reach = np.linalg.norm((h[9, :2] - h[0, :2]) * scale) * 2.0  # a hand's length, about
            dist = {s: np.linalg.norm((h[0, :2] - image[_HAND_POINTS[s][0], :2]) * scale) for s in sides}
            s = min(dist, key=dist.get)
            if dist[s] <= reach and (s not in out or dist[s] < np.linalg.norm(
                    (out[s][0, :2] - image[_HAND_POINTS[s][0], :2]) * scale)):
                out[s] = h
        return out.get("left"), out.get("right")

    def hand_graph(self, rgb: np.ndarray) -> int:
        """Run the hand graph alone on an image (pose+hands; for the bench): hands found."""
        if self._hands is None:
            raise ValueError("the holistic graph has no separate hand graph")
        res = self._hands.process(np.ascontiguousarray(rgb))
        return len(res.multi_hand_landmarks or [])

    def close(self) -> None:
        self._graph.close()
        if self._hands is not None:
            self._hands.close()
