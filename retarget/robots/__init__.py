"""Robot descriptions, one folder per robot: its MJCF, body map and (optionally) servo table.

The servo table (servos.json) is read and validated once here, by dynamixel.servo_table,
with each servo's joint limits from the MJCF; the bus driver takes `Robot.servos` as it is.

`load_robot(name)` reads a folder into a frozen `Robot` record. The robot's joint order is
the order of its position actuators (for the OP3, the servo IDs 1..20); every list and
array of joint values in retarget/, sim/ and the bus uses that order.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import mujoco
import numpy as np

from dynamixel.servo_table import ServoTable, read_servo_table
from retarget.body_map import BodyMap, load_body_map
from retarget.errors import RetargetError

ROBOTS_DIR = Path(__file__).resolve().parent


def known_robots() -> tuple[str, ...]:
    """Names of the robot folders (each holds a body_map.json)."""
    return tuple(sorted(p.parent.name for p in ROBOTS_DIR.glob("*/body_map.json")))


@dataclass(frozen=True, eq=False)
class Robot:
    name: str
    folder: Path
    mjcf_path: Path
    model: mujoco.MjModel
    body_map: BodyMap
    joint_names: tuple[str, ...]  # robot joint order = actuator order
    joint_limits: np.ndarray  # (n, 2) [rad] from the MJCF joint ranges
    joint_ids: np.ndarray  # (n,) MuJoCo joint ids
    qpos_index: np.ndarray  # (n,) addresses in qpos
    dof_index: np.ndarray  # (n,) addresses in qvel
    actuator_ids: np.ndarray  # (n,)
    servos: ServoTable | None  # None when the robot has no servos.json
    height: float  # [m]

    @property
    def n_joints(self) -> int:
        return len(self.joint_names)

    def joint_index(self, name: str) -> int:
        """Position of a joint in the robot order; the error lists the joints."""
        try:
            return self.joint_names.index(name)
        except ValueError:
            raise RetargetError(f"robot {self.name!r} has no joint {name!r}; joints are: "
                                f"{', '.join(self.joint_names)}") from None


def load_robot(name: str, folder: Path | str | None = None) -> Robot:
    """Load the robot `name` from retarget/robots/<name>/ (or from `folder`)."""
    if folder is None:
        if name not in known_robots():
            raise RetargetError(
                f"unknown robot {name!r}; known robots are: {', '.join(known_robots())}")
        folder = ROBOTS_DIR / name
    folder = Path(folder)
    map_path = folder / "body_map.json"
    try:
        mjcf = json.loads(map_path.read_text())["mjcf"]
    except (OSError, KeyError, json.JSONDecodeError) as e:
        raise RetargetError(f"{map_path}: cannot read the robot's body map ({e})") from None
    mjcf_path = folder / mjcf
    try:
        model = mujoco.MjModel.from_xml_path(str(mjcf_path))
    except ValueError as e:
        raise RetargetError(f"{mjcf_path}: MuJoCo cannot load it: {e}") from None
    body_map = load_body_map(map_path, model)

    names, jids = [], []
    for a in range(model.nu):
        if model.actuator_trntype[a] != mujoco.mjtTrn.mjTRN_JOINT:
            raise RetargetError(f"{mjcf_path}: actuator {a} does not drive a joint")
        j = int(model.actuator_trnid[a, 0])
        if model.jnt_type[j] != mujoco.mjtJoint.mjJNT_HINGE:
            raise RetargetError(f"{mjcf_path}: actuator {a} drives a non-hinge joint")
        if not model.jnt_limited[j]:
            raise RetargetError(f"{mjcf_path}: joint {mujoco.mj_id2name(model, 3, j)!r} "
                                "has no range; every actuated joint needs limits")
        names.append(mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_JOINT, j))
        jids.append(j)
    jids = np.array(jids, dtype=int)
    if model.jnt_type[0] != mujoco.mjtJoint.mjJNT_FREE:
        raise RetargetError(f"{mjcf_path}: the first joint must be the root's free joint")
    joint_names = tuple(names)
    limits = model.jnt_range[jids].copy()
    servo_path = folder / "servos.json"
    return Robot(
        name=name, folder=folder, mjcf_path=mjcf_path, model=model, body_map=body_map,
        joint_names=joint_names, joint_limits=limits, joint_ids=jids,
        qpos_index=model.jnt_qposadr[jids].copy(), dof_index=model.jnt_dofadr[jids].copy(),
        actuator_ids=np.arange(model.nu), servos=read_servo_table(servo_path, joint_names, limits) if servo_path.exists() else None,
        height=body_map.height,
    )


def load_servo_table(name: str) -> ServoTable:
    """The servo table of the robot `name`; an error naming the robots that have one."""
    servos = load_robot(name).servos
    if servos is None:
        having = [r for r in known_robots() if (ROBOTS_DIR / r / "servos.json").exists()]
        raise RetargetError(f"robot {name!r} has no servo table (servos.json); robots with one: "
                            f"{', '.join(having)}")
    return servos
