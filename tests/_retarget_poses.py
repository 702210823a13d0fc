"""Human poses built by hand for the retargeting and simulation tests (y-up world)."""

import numpy as np

from marrs.skeleton import JOINT_INDEX, LEFT_HAND, RIGHT_HAND, Skeleton

STAND = Skeleton.default().pelvis_standing_height()


def tpose() -> np.ndarray:
    pose = np.zeros((56, 3))
    pose[55] = (0.0, STAND, 0.0)
    return pose


def arms_down() -> np.ndarray:
    pose = tpose()
    pose[JOINT_INDEX["left_shoulder"]] = (0, 0, -1.45)
    pose[JOINT_INDEX["right_shoulder"]] = (0, 0, 1.45)
    return pose


def reach(amount: float = 1.0) -> np.ndarray:
    """Right arm reaching forward (a handshake offer), elbow slightly bent."""
    pose = arms_down()
    pose[JOINT_INDEX["right_shoulder"]] = (0, 1.4 * amount, 1.45 * (1 - amount))
    pose[JOINT_INDEX["right_elbow"]] = (0, 0.4 * amount, 0)
    return pose


def squat(depth: float = 0.5) -> np.ndarray:
    pose = arms_down()
    for side in ("left", "right"):
        pose[JOINT_INDEX[f"{side}_hip"]] = (-depth, 0, 0)
        pose[JOINT_INDEX[f"{side}_knee"]] = (2 * depth, 0, 0)
        pose[JOINT_INDEX[f"{side}_ankle"]] = (-depth, 0, 0)
    # Keep the feet on the ground: the pelvis drops by the legs' shortening.
    pose[55, 1] = STAND - 0.81 * (1 - np.cos(depth))
    return pose


def fist(curl: float = 1.2) -> np.ndarray:
    """Arms down, every finger joint curled by `curl` [rad] towards the palm."""
    pose = arms_down()
    for rows, s in ((LEFT_HAND, -1.0), (RIGHT_HAND, 1.0)):
        for r in rows:
            pose[r] = (0, 0, s * curl)
    for side in ("left", "right"):
        for k in (1, 2, 3):
            pose[JOINT_INDEX[f"{side}_thumb{k}"]] = (curl * 0.5, 0, 0)
    return pose


def motion(frames: int = 60) -> np.ndarray:
    """T-pose -> arms down -> right-arm reach, with a slow squat and a turn."""
    out = []
    for t in range(frames):
        a = t / (frames - 1)
        p = reach(min(1.0, 2 * a)) if a > 0 else tpose()
        if a < 0.25:
            p = tpose() * (1 - 4 * a) + arms_down() * (4 * a)
        sq = squat(0.3 * a)
        for side in ("left", "right"):
            for j in ("hip", "knee", "ankle"):
                p[JOINT_INDEX[f"{side}_{j}"]] = sq[JOINT_INDEX[f"{side}_{j}"]]
        p[55, 1] = sq[55, 1]
        p[0] = (0, 0.3 * a, 0)
        p[55, 2] = 0.2 * a
        out.append(p)
    return np.array(out)


def robot_without_feet(folder):
    """The humanoid with no `feet` in its body map (a user robot that cannot stand), as
    folder/nofeet.xml; -> its path."""
    import json
    import shutil

    from retarget.robots import ROBOTS_DIR

    src = ROBOTS_DIR / "humanoid"
    shutil.copy(src / "humanoid.xml", folder / "nofeet.xml")
    bmap = json.loads((src / "body_map.json").read_text())
    bmap.pop("feet")
    bmap["mjcf"] = "nofeet.xml"
    (folder / "nofeet.body_map.json").write_text(json.dumps(bmap))
    return str(folder / "nofeet.xml")
