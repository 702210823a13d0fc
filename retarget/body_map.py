"""The human-to-robot body map: which robot frames follow which human joints, and how.

Read from a robot folder's `body_map.json` and checked against the robot's model, so a
map that names a missing body, site, joint or human joint fails at load with the name.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import mujoco
import numpy as np

from marrs.skeleton import JOINT_INDEX, JOINT_NAMES
from retarget.errors import RetargetError
from retarget.filtering import OneEuroConfig
from retarget.smoothing import SmootherConfig

FRAME_TYPES = ("body", "site")


@dataclass(frozen=True)
class FrameMap:
    """One IK frame task: robot `frame` follows human joint `human`."""

    frame: str
    type: str  # "body" | "site"
    human: str
    position_weight: float
    rotation_weight: float
    position_offset: tuple[float, float, float]  # [m] in the robot frame's axes
    rotation_from: str  # human joint whose orientation the frame follows (default: human)


@dataclass(frozen=True)
class FingerMap:
    """Robot finger joint <- summed flexion of human finger joints about `axis`.

    `axis` is the flexion axis in the human canonical frame (x left, y up, z forward).
    """

    joint: str
    human: tuple[str, ...]
    axis: tuple[float, float, float]
    scale: float
    offset: float  # [rad]


@dataclass(frozen=True)
class BodyMap:
    mjcf: str
    root: str  # the free-floating body
    height: float  # standing height of the robot [m]
    posture_cost: float
    velocity_limit: float  # [rad/s] for every actuated joint
    frames: tuple[FrameMap, ...]
    feet: tuple[str, ...]  # foot geoms (for foot sliding)
    collision_pairs: tuple[tuple[tuple[str, ...], tuple[str, ...]], ...]
    collision_avoidance: bool  # the IK's default: avoid the collision pairs
    collision_distance: float  # [m] the gap it keeps between them
    direct: dict[str, tuple[str, ...]]  # robot joint -> chain of human joints
    fingers: tuple[FingerMap, ...]
    filter: OneEuroConfig  # the robot's default output filter (tuned per robot)
    smoother: SmootherConfig  # its offline (whole-clip) smoother, tuned per robot


def _human(name: str, where: str) -> str:
    if name not in JOINT_INDEX:
        raise RetargetError(
            f"{where}: unknown human joint {name!r}; joints are: {', '.join(JOINT_NAMES)}")
    return name


def _need(model: mujoco.MjModel, obj: mujoco.mjtObj, name: str, kind: str, where: str) -> None:
    if mujoco.mj_name2id(model, obj, name) < 0:
        count = {"body": model.nbody, "site": model.nsite, "joint": model.njnt,
                 "geom": model.ngeom}[kind]
        known = [mujoco.mj_id2name(model, obj, i) for i in range(count)]
        known = [k for k in known if k]
        raise RetargetError(
            f"{where}: {kind} {name!r} not found in the model; {kind}s are: {', '.join(known)}")


def load_body_map(path: Path, model: mujoco.MjModel) -> BodyMap:
    """Parse `path` and check every name in it against `model`."""
    try:
        raw = json.loads(Path(path).read_text())
    except (OSError, json.JSONDecodeError) as e:
        raise RetargetError(f"cannot read body map {path}: {e}") from None
    where = str(path)
    try:
        frames = tuple(
            FrameMap(
                frame=f["frame"], type=f.get("type", "body"), human=f["human"],
                position_weight=float(f.get("position_weight", 1.0)),
                rotation_weight=float(f.get("rotation_weight", 0.0)),
                position_offset=tuple(float(x) for x in f.get("position_offset", (0, 0, 0))),
                rotation_from=f.get("rotation_from", f["human"]),
            )
            for f in raw["frames"]
        )
        fingers = tuple(
            FingerMap(joint=f["joint"], human=tuple(f["human"]),
                      axis=tuple(float(x) for x in f["axis"]),
                      scale=float(f.get("scale", 1.0)), offset=float(f.get("offset", 0.0)))
            for f in raw.get("fingers", ())
        )
        bmap = BodyMap(
            mjcf=raw["mjcf"], root=raw["root"], height=float(raw["height"]),
            posture_cost=float(raw.get("posture_cost", 0.02)),
            velocity_limit=float(raw.get("velocity_limit", 6.0)),
            frames=frames, feet=tuple(raw.get("feet", ())),
            collision_pairs=tuple((tuple(a), tuple(b)) for a, b in raw.get("collision_pairs", ())),
            collision_avoidance=bool(raw.get("collision_avoidance", False)),
            collision_distance=float(raw.get("collision_distance", 0.005)),
            direct={k: tuple(v) for k, v in raw.get("direct", {}).items()},
            fingers=fingers,
            filter=OneEuroConfig(**raw.get("filter", {})),
            smoother=SmootherConfig(**raw.get("smoother", {})),
        )
    except (KeyError, TypeError, ValueError) as e:
        raise RetargetError(f"{where}: malformed body map ({type(e).__name__}: {e})") from None

    _need(model, mujoco.mjtObj.mjOBJ_BODY, bmap.root, "body", f"{where} root")
    for f in bmap.frames:
        if f.type not in FRAME_TYPES:
            raise RetargetError(
                f"{where}: frame {f.frame!r} has type {f.type!r}; types are: {', '.join(FRAME_TYPES)}")
        obj = mujoco.mjtObj.mjOBJ_BODY if f.type == "body" else mujoco.mjtObj.mjOBJ_SITE
        _need(model, obj, f.frame, f.type, f"{where} frame")
        _human(f.human, f"{where} frame {f.frame!r}")
        _human(f.rotation_from, f"{where} frame {f.frame!r} rotation_from")
        if f.position_weight < 0 or f.rotation_weight < 0:
            raise RetargetError(f"{where}: frame {f.frame!r} has a negative weight")
    if not any(f.human == "pelvis" for f in bmap.frames):
        raise RetargetError(f"{where}: no frame follows the human 'pelvis'")
    for g in bmap.feet:
        _need(model, mujoco.mjtObj.mjOBJ_GEOM, g, "geom", f"{where} feet")
    for a, b in bmap.collision_pairs:
        for g in a + b:
            _need(model, mujoco.mjtObj.mjOBJ_GEOM, g, "geom", f"{where} collision_pairs")
    for j, chain in bmap.direct.items():
        _need(model, mujoco.mjtObj.mjOBJ_JOINT, j, "joint", f"{where} direct")
        for h in chain:
            _human(h, f"{where} direct {j!r}")
    for f in bmap.fingers:
        _need(model, mujoco.mjtObj.mjOBJ_JOINT, f.joint, "joint", f"{where} fingers")
        for h in f.human:
            _human(h, f"{where} fingers {f.joint!r}")
        if not np.isclose(np.linalg.norm(f.axis), 1.0, atol=1e-3):
            raise RetargetError(f"{where}: finger {f.joint!r} axis {f.axis} is not a unit vector")
    return bmap
