"""The human-to-robot body map: which robot frames follow which human joints, and how.

Read from a robot folder's `body_map.json` (`read_body_map`) and checked against the
robot's model (`check_body_map`), so a map that names a missing body, site, joint, geom
or human joint fails at load with the file, the name and the names the model has.

Besides the mapping, a map may complete a description it does not own (a Menagerie
file loaded from its installed package, never copied): `sites` to add (hand, head and
foot frames), `joint_ranges` where the file gives none, `position_actuators` where it
has torque motors, and `calibration`, the joint angles of the robot's T-pose (the human
rest pose) when its zero pose is not one. `feet` and `collision_pairs` name geoms or
bodies (a body stands for its colliding geoms).
"""

from __future__ import annotations

import json
import re
from dataclasses import dataclass, field, fields, replace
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
class SiteSpec:
    """A site the map adds to the model: `name` on `body` at `pos` [m] in its frame."""

    name: str
    body: str
    pos: tuple[float, float, float]


@dataclass(frozen=True)
class PositionActuators:
    """Motor actuators replaced by position servos: kp [N m/rad], kv [N m s/rad] per joint,
    each from the first regular expression (full match) in the table naming it; the force
    range is the motor's control range (its torque limit)."""

    kp: tuple[tuple[str, float], ...]
    kv: tuple[tuple[str, float], ...]

    def gains(self, joint: str) -> tuple[float, float] | None:
        kp = next((v for pat, v in self.kp if re.fullmatch(pat, joint)), None)
        kv = next((v for pat, v in self.kv if re.fullmatch(pat, joint)), 0.0)
        return None if kp is None else (kp, kv)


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
    # Completing the description (see the module doc):
    sites: tuple[SiteSpec, ...] = ()
    joint_ranges: dict[str, tuple[float, float]] = field(default_factory=dict)  # [rad]
    position_actuators: PositionActuators | None = None
    calibration: dict[str, float] = field(default_factory=dict)  # T-pose joint angles [rad]
    joint_order: tuple[str, ...] = ()  # the robot's joint order (default: its actuators')
    # [rad] how far a hanging arm's targets are turned out from the body (scaling.py)
    arm_abduction: float = 0.0
    legs: str = "stand"  # the balanced IK's default legs mode (retarget/balance.py)
    # its joint controllers take a torque feed-forward: the simulation sends the static
    # torques of the measured pose with each target (sim/servo.py)
    torque_feedforward: bool = False
    # the output filter while the IK balances the robot (legs follow or stand; None: the
    # `filter` above): a lower cutoff, so the generated upper body's fast swings do not
    # throw the robot off its feet, at more lag (docs/retarget.md)
    balance_filter: OneEuroConfig | None = None
    # and in stand (None: balance_filter): the careful mode for a first run on hardware,
    # where the legs cannot take up the upper body's swings, slower still
    stand_filter: OneEuroConfig | None = None


def _filter_config(raw, key: str, where: str) -> OneEuroConfig:
    """A body map's output filter (`filter`, `balance_filter`, `stand_filter`): its keys
    and values checked by name."""
    valid = [f.name for f in fields(OneEuroConfig)]
    if not isinstance(raw, dict):
        raise RetargetError(f"{where}: {key} must be an object with {', '.join(valid)}; got {raw!r}")
    unknown = sorted(set(raw) - set(valid))
    if unknown:
        raise RetargetError(f"{where}: {key} has unknown key(s) {', '.join(unknown)}; "
                            f"valid: {', '.join(valid)}")
    cfg = OneEuroConfig(**raw)
    for name in ("min_cutoff", "d_cutoff"):
        v = getattr(cfg, name)
        if not (isinstance(v, (int, float)) and np.isfinite(v) and v > 0):
            raise RetargetError(f"{where}: {key}.{name} {v!r} must be a number of Hz > 0")
    if not (isinstance(cfg.beta, (int, float)) and np.isfinite(cfg.beta) and cfg.beta >= 0):
        raise RetargetError(f"{where}: {key}.beta {cfg.beta!r} must be a number >= 0")
    if not (isinstance(cfg.order, int) and cfg.order >= 1):
        raise RetargetError(f"{where}: {key}.order {cfg.order!r} must be an integer >= 1")
    return cfg


def _human(name: str, where: str) -> str:
    if name not in JOINT_INDEX:
        raise RetargetError(
            f"{where}: unknown human joint {name!r}; joints are: {', '.join(JOINT_NAMES)}")
    return name


def names_of(model: mujoco.MjModel, kind: str) -> list[str]:
    """The named bodies, sites, joints or geoms of `model`."""
    obj, count = {"body": (mujoco.mjtObj.mjOBJ_BODY, model.nbody),
                  "site": (mujoco.mjtObj.mjOBJ_SITE, model.nsite),
                  "joint": (mujoco.mjtObj.mjOBJ_JOINT, model.njnt),
                  "geom": (mujoco.mjtObj.mjOBJ_GEOM, model.ngeom)}[kind]
    return [n for n in (mujoco.mj_id2name(model, obj, i) for i in range(count)) if n]


def _need(model: mujoco.MjModel, obj: mujoco.mjtObj, name: str, kind: str, where: str) -> None:
    if mujoco.mj_name2id(model, obj, name) < 0:
        raise RetargetError(f"{where}: {kind} {name!r} not found in the model; "
                            f"{kind}s are: {', '.join(names_of(model, kind))}")


def _need_frame(model: mujoco.MjModel, name: str, kind: str, where: str) -> None:
    """A frame task's body or site; the error lists the model's bodies and sites."""
    obj = mujoco.mjtObj.mjOBJ_BODY if kind == "body" else mujoco.mjtObj.mjOBJ_SITE
    if mujoco.mj_name2id(model, obj, name) < 0:
        raise RetargetError(
            f"{where}: {kind} {name!r} not found in the model; its frames are bodies: "
            f"{', '.join(names_of(model, 'body'))}; sites: {', '.join(names_of(model, 'site')) or '(none)'}")


def colliding_geoms(model: mujoco.MjModel, body: int) -> list[str]:
    """Names of the colliding geoms of body id `body`."""
    return [mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_GEOM, g) for g in range(model.ngeom)
            if model.geom_bodyid[g] == body and (model.geom_contype[g] or model.geom_conaffinity[g])]


def _geoms(model: mujoco.MjModel, names: tuple[str, ...], where: str) -> tuple[str, ...]:
    """Geom names, a body name standing for its colliding geoms."""
    out: list[str] = []
    for n in names:
        if mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, n) >= 0:
            out.append(n)
            continue
        b = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, n)
        if b < 0:
            raise RetargetError(
                f"{where}: {n!r} is neither a geom nor a body of the model; bodies are: "
                f"{', '.join(names_of(model, 'body'))}; geoms are: {', '.join(names_of(model, 'geom'))}")
        geoms = colliding_geoms(model, b)
        if not geoms:
            raise RetargetError(f"{where}: body {n!r} has no colliding geom")
        out.extend(g for g in geoms if g not in out)
    return tuple(out)


def _pairs(table: dict, where: str) -> tuple[tuple[str, float], ...]:
    if isinstance(table, (int, float)):
        return ((".*", float(table)),)
    out = []
    for pat, v in table.items():
        try:
            re.compile(pat)
        except re.error as e:
            raise RetargetError(f"{where}: bad joint pattern {pat!r} ({e})") from None
        out.append((pat, float(v)))
    return tuple(out)


def read_body_map(path: Path) -> BodyMap:
    """Parse `path` (no model checks: `check_body_map`)."""
    try:
        raw = json.loads(Path(path).read_text())
    except (OSError, json.JSONDecodeError, UnicodeDecodeError) as e:
        raise RetargetError(f"cannot read body map {path}: {e}") from None
    where = str(path)
    if not isinstance(raw, dict):
        raise RetargetError(f"{where}: a body map is a JSON object, got {type(raw).__name__}")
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
        sites = tuple(SiteSpec(name=str(s["name"]), body=str(s["body"]),
                               pos=tuple(float(x) for x in s.get("pos", (0, 0, 0))))
                      for s in raw.get("sites", ()))
        ranges = {str(j): (float(lo), float(hi)) for j, (lo, hi) in raw.get("joint_ranges", {}).items()}
        pa = raw.get("position_actuators")
        actuators = (PositionActuators(kp=_pairs(pa["kp"], where), kv=_pairs(pa.get("kv", {}), where))
                     if pa is not None else None)
        bmap = BodyMap(
            mjcf=raw.get("mjcf", ""), root=raw["root"], height=float(raw["height"]),
            posture_cost=float(raw.get("posture_cost", 0.02)),
            velocity_limit=float(raw.get("velocity_limit", 6.0)),
            frames=frames, feet=tuple(raw.get("feet", ())),
            collision_pairs=tuple((tuple(a), tuple(b)) for a, b in raw.get("collision_pairs", ())),
            collision_avoidance=bool(raw.get("collision_avoidance", False)),
            collision_distance=float(raw.get("collision_distance", 0.005)),
            direct={k: tuple(v) for k, v in raw.get("direct", {}).items()},
            fingers=fingers,
            filter=_filter_config(raw.get("filter", {}), "filter", where),
            smoother=SmootherConfig(**raw.get("smoother", {})),
            sites=sites, joint_ranges=ranges, position_actuators=actuators,
            calibration={str(k): float(v) for k, v in raw.get("calibration", {}).items()},
            joint_order=tuple(str(j) for j in raw.get("joint_order", ())),
            arm_abduction=float(raw.get("arm_abduction", 0.0)),
            legs=str(raw.get("legs", "stand")),
            torque_feedforward=raw.get("torque_feedforward", False),
            **{key: _filter_config(raw[key], key, where) if key in raw else None
               for key in ("balance_filter", "stand_filter")},
        )
    except (KeyError, TypeError, ValueError, AttributeError) as e:
        raise RetargetError(f"{where}: malformed body map ({type(e).__name__}: {e})") from None
    if not isinstance(bmap.torque_feedforward, bool):
        raise RetargetError(f"{where}: torque_feedforward {bmap.torque_feedforward!r} is not true or false")
    if bmap.legs not in ("follow", "stand"):
        raise RetargetError(f"{where}: legs {bmap.legs!r} is not follow or stand")
    for j, (lo, hi) in bmap.joint_ranges.items():
        if not (np.isfinite(lo) and np.isfinite(hi) and lo < hi):
            raise RetargetError(f"{where}: joint_ranges {j!r} [{lo}, {hi}] is not a range")
    return bmap


def load_body_map(path: Path, model: mujoco.MjModel) -> BodyMap:
    """Parse `path` and check every name in it against `model`."""
    return check_body_map(read_body_map(path), model, str(path))


def check_body_map(bmap: BodyMap, model: mujoco.MjModel, where: str) -> BodyMap:
    """Check every name of `bmap` against `model`; returns it with `feet` and
    `collision_pairs` resolved to geom names."""
    _need(model, mujoco.mjtObj.mjOBJ_BODY, bmap.root, "body", f"{where} root")
    for f in bmap.frames:
        if f.type not in FRAME_TYPES:
            raise RetargetError(
                f"{where}: frame {f.frame!r} has type {f.type!r}; types are: {', '.join(FRAME_TYPES)}")
        _need_frame(model, f.frame, f.type, f"{where} frame")
        _human(f.human, f"{where} frame {f.frame!r}")
        _human(f.rotation_from, f"{where} frame {f.frame!r} rotation_from")
        if f.position_weight < 0 or f.rotation_weight < 0:
            raise RetargetError(f"{where}: frame {f.frame!r} has a negative weight")
    if not any(f.human == "pelvis" for f in bmap.frames):
        raise RetargetError(f"{where}: no frame follows the human 'pelvis'")
    feet = _geoms(model, bmap.feet, f"{where} feet")
    pairs = tuple((_geoms(model, a, f"{where} collision_pairs"),
                   _geoms(model, b, f"{where} collision_pairs")) for a, b in bmap.collision_pairs)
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
    for j in bmap.calibration:
        _need(model, mujoco.mjtObj.mjOBJ_JOINT, j, "joint", f"{where} calibration")
    return replace(bmap, feet=feet, collision_pairs=pairs)
