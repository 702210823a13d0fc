"""Human skeletons drawn into a MuJoCo scene as capsules, and frames of people
(`sim.render.write_video` writes them).

Positions come in MuJoCo's z-up world (`retarget.frames.positions_to_mujoco`). The paper's
colours: the actor blue, the reactor red.
"""

from __future__ import annotations

from collections.abc import Iterator

import mujoco
import numpy as np

from marrs.skeleton import BONES, HAND_JOINTS, JOINT_INDEX
from sim.render import camera_for

ACTOR_RGBA = (0.20, 0.40, 0.95, 1.0)
REACTOR_RGBA = (0.92, 0.22, 0.20, 1.0)

_THIN = {j for j in HAND_JOINTS} | {JOINT_INDEX[n] for n in ("jaw", "left_eye", "right_eye")}

FLOOR_XML = """
<mujoco>
  <visual><headlight ambient="0.35 0.35 0.35" diffuse="0.5 0.5 0.5"/>
    <global offwidth="1920" offheight="1080"/><quality shadowsize="1024" offsamples="2" numslices="12" numstacks="6"/></visual>
  <asset>
    <texture name="grid" type="2d" builtin="checker" rgb1=".82 .82 .80" rgb2=".72 .72 .70"
      width="256" height="256"/>
    <material name="grid" texture="grid" texrepeat="8 8"/>
  </asset>
  <worldbody>
    <light pos="0 0 4" dir="0 0 -1" diffuse="0.6 0.6 0.6"/>
    <geom name="floor" type="plane" size="6 6 0.1" material="grid"/>
  </worldbody>
</mujoco>
"""


def add_skeleton_geoms(scene: mujoco.MjvScene, positions: np.ndarray, rgba) -> None:
    """Append capsules for the bones and a sphere for the head of one skeleton (55, 3)."""
    rgba = np.asarray(rgba, dtype=np.float32)
    for child, parent in BONES:
        if child in (JOINT_INDEX["left_eye"], JOINT_INDEX["right_eye"], JOINT_INDEX["jaw"]):
            continue
        radius = 0.006 if child in _THIN else 0.028
        _connector(scene, mujoco.mjtGeom.mjGEOM_CAPSULE, radius, positions[parent], positions[child], rgba)
    head = positions[JOINT_INDEX["head"]] + np.array([0.0, 0.0, 0.07]) * _scale(positions)
    _sphere(scene, head, 0.095 * _scale(positions), rgba)


def _scale(positions: np.ndarray) -> float:
    return float(np.linalg.norm(positions[JOINT_INDEX["left_knee"]] - positions[JOINT_INDEX["left_hip"]]) / 0.40)


def _connector(scene, kind, radius, a, b, rgba) -> None:
    if scene.ngeom >= scene.maxgeom:
        return
    g = scene.geoms[scene.ngeom]
    mujoco.mjv_initGeom(g, kind, np.zeros(3), np.zeros(3), np.eye(3).ravel(), rgba)
    mujoco.mjv_connector(g, kind, radius, np.asarray(a, np.float64), np.asarray(b, np.float64))
    scene.ngeom += 1


def _sphere(scene, center, radius, rgba) -> None:
    if scene.ngeom >= scene.maxgeom:
        return
    g = scene.geoms[scene.ngeom]
    mujoco.mjv_initGeom(g, mujoco.mjtGeom.mjGEOM_SPHERE, np.array([radius, 0, 0]),
                        np.asarray(center, np.float64), np.eye(3).ravel(), rgba)
    scene.ngeom += 1


def frame_camera(points: np.ndarray, azimuth: float = 90.0, elevation: float = -15.0,
                 distance: float | None = None) -> mujoco.MjvCamera:
    """A camera on people (`points (..., 3)`): wider than the robot's, never nearer than 2.2 m."""
    return camera_for(points, azimuth, elevation, distance, per_extent=1.6, least=2.2)


def render_people(people: list[tuple[np.ndarray, tuple]], width: int = 640, height: int = 480,
                  camera: mujoco.MjvCamera | None = None, **camera_kw) -> Iterator[np.ndarray]:
    """RGB frames (H, W, 3) of skeleton sequences [(positions (T, 55, 3) z-up, rgba), ...]."""
    model = mujoco.MjModel.from_xml_string(FLOOR_XML)
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    cam = camera or frame_camera(np.concatenate([p for p, _ in people], 0), **camera_kw)
    frames = min(len(p) for p, _ in people)
    with mujoco.Renderer(model, height, width) as renderer:
        for t in range(frames):
            renderer.update_scene(data, camera=cam)
            for positions, rgba in people:
                add_skeleton_geoms(renderer.scene, positions[t], rgba)
            yield renderer.render().copy()


VIEWS = {"side": (90.0, -12.0), "front": (180.0, -10.0), "behind": (0.0, -12.0), "top": (90.0, -75.0)}


def view_angles(actor: np.ndarray, reactor: np.ndarray, view: str) -> tuple[float, float]:
    """Camera azimuth and elevation [deg] for a named view of a pair (T, 55, 3) z-up.

    'side' looks across the line between them, 'front' at the actor's face, 'behind' over
    the actor's shoulder, 'top' from above.
    """
    if view not in VIEWS:
        raise ValueError(f"unknown view {view!r}; views are: {', '.join(VIEWS)}")
    d = reactor[0, 0, :2] - actor[0, 0, :2]
    base = float(np.degrees(np.arctan2(d[1], d[0]))) if np.linalg.norm(d) > 1e-6 else 0.0
    az, el = VIEWS[view]
    return base + az, el
