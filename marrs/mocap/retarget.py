"""Rest-pose retargeting between a BVH skeleton and SMPL-X (numpy).

Reading: the file's joints are matched to SMPL-X joints by a name map (names.py); its axes
(which way is up and forward) and unit are taken from its rest skeleton unless given. Where
the file's rest pose differs from the SMPL-X T-pose (an A-pose, bones along other axes),
each joint gets a rest alignment R_j: the rotation taking the SMPL-X rest directions to its
children onto the file's (a best fit over several children; with one child, the parent's
alignment followed by the smallest swing, so the twist comes down the chain). Then, with A
the file-to-SMPL-X axes and G the file's world rotations,

    world_j = A G_j A^T R_j,    local_j = world_parent^T world_j.

Writing does the inverse on the project's skeleton, optionally in another rest pose.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from marrs.errors import MocapError
from marrs.kinematics import forward_kinematics
from marrs.mocap.align import smallest_rotations
from marrs.mocap.bvh import Bvh, BvhJoint, euler_channels, format_bvh, read_bvh, rotation_values
from marrs.mocap.clip import FPS, MocapClip, ground_shift, resample
from marrs.mocap.names import PROFILES, REQUIRED, normalise, profile, writing_names
from marrs.rotations import matrix_to_axis_angle, rot_z
from marrs.skeleton import (
    FINGERTIP_LENGTH,
    HEAD_TOP_OFFSET,
    JOINT_INDEX,
    JOINT_NAMES,
    N_JOINTS,
    N_ROWS,
    PARENTS,
    TRANSL_ROW,
    Skeleton,
)  # fmt: skip

UNITS = {"m": 1.0, "dm": 0.1, "cm": 0.01, "mm": 0.001, "inch": 0.0254, "ft": 0.3048}
_AXIS = {"x": 0, "y": 1, "z": 2}
CHILDREN: tuple[tuple[int, ...], ...] = tuple(
    tuple(c for c in range(N_JOINTS) if PARENTS[c] == j) for j in range(N_JOINTS))


def axis_vector(spec: str) -> np.ndarray:
    """'y', '+z', '-x' -> the unit vector."""
    s = spec.strip().lower()
    sign = -1.0 if s.startswith("-") else 1.0
    s = s.lstrip("+-")
    if s not in _AXIS:
        raise MocapError(f"axis {spec!r}: use x, y or z with an optional sign, e.g. '-z'")
    v = np.zeros(3)
    v[_AXIS[s]] = sign
    return v


def axes_matrix(up: str, forward: str) -> np.ndarray:
    """A (3, 3): file coordinates -> SMPL-X's (x left, y up, z forward), for a file whose
    up and forward (the way the subject faces at rest) are the axes named."""
    u, f = axis_vector(up), axis_vector(forward)
    if abs(u @ f) > 0.5:
        raise MocapError(f"up {up!r} and forward {forward!r} must be different axes")
    return np.stack([np.cross(u, f), u, f])


def _snap(v: np.ndarray) -> np.ndarray:
    out = np.zeros(3)
    k = int(np.argmax(np.abs(v)))
    out[k] = np.sign(v[k])
    return out


def smallest_rotation(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """The rotation of least angle taking direction a onto direction b (3, 3)."""
    return smallest_rotations(a, b)


def best_rotation(src: np.ndarray, dst: np.ndarray) -> np.ndarray | None:
    """Rotation R with R src_i ~ dst_i over unit directions (n, 3) (Kabsch); None when the
    directions are (nearly) collinear and leave the twist open."""
    src = src / np.linalg.norm(src, axis=1, keepdims=True)
    dst = dst / np.linalg.norm(dst, axis=1, keepdims=True)
    u, s, vt = np.linalg.svd(src.T @ dst)
    if len(src) < 2 or s[1] < 1e-3 * s[0]:
        return None
    d = np.sign(np.linalg.det(vt.T @ u.T))
    return vt.T @ np.diag([1.0, 1.0, d]) @ u.T


def _mapped_below(j: int, mapping: dict[int, int]) -> list[int]:
    """The nearest mapped SMPL-X joints below j, one per branch."""
    out = []
    for c in CHILDREN[j]:
        out += [c] if c in mapping else _mapped_below(c, mapping)
    return out


def rest_alignment(rest_smplx: np.ndarray, rest_file: np.ndarray, mapping: dict[int, int]
                   ) -> np.ndarray:
    """R (55, 3, 3): per SMPL-X joint, the world rotation that puts its rest directions
    onto the file's rest directions (`rest_file` already in SMPL-X axes and scale)."""
    R = np.broadcast_to(np.eye(3), (N_JOINTS, 3, 3)).copy()
    for j in range(N_JOINTS):
        parent_R = R[PARENTS[j]] if j else np.eye(3)
        below = _mapped_below(j, mapping) if j in mapping else []
        if not below:
            R[j] = parent_R
            continue
        d_s = rest_smplx[below] - rest_smplx[j]
        d_f = rest_file[[mapping[c] for c in below]] - rest_file[mapping[j]]
        fit = best_rotation(d_s, d_f)
        if fit is None:  # one direction: the parent's twist, then the smallest swing
            fit = smallest_rotation(parent_R @ d_s.mean(0), d_f.mean(0)) @ parent_R
        R[j] = fit
    return R


def match_names(bvh: Bvh, names: str | dict[str, str] | None = None) -> tuple[str, dict[int, int]]:
    """(map name, {SMPL-X joint index: file joint index}). `names`: a map's name, a dict
    {SMPL-X joint: file joint} laid over the best-fitting map, or None to pick the map
    that matches most joints."""
    by_norm: dict[str, int] = {}
    for i, j in enumerate(bvh.joints):
        by_norm.setdefault(normalise(j.name), i)
    user: dict[str, str] = {}
    if isinstance(names, dict):
        user, names = names, None
    candidates = [profile(names)] if names else list(PROFILES)
    best: tuple[int, str, dict[int, int]] | None = None
    for prof in candidates:
        m = _apply(PROFILES[prof], by_norm)
        score = sum(JOINT_INDEX[r] in m for r in REQUIRED) * 100 + len(m)
        if best is None or score > best[0]:
            best = (score, prof, m)
    _, prof, mapping = best
    for smplx_name, file_name in user.items():
        if smplx_name not in JOINT_INDEX:
            raise MocapError(f"name map: {smplx_name!r} is not an SMPL-X joint; joints are: "
                             + ", ".join(JOINT_NAMES))
        if normalise(file_name) not in by_norm:
            raise MocapError(f"{bvh.path}: the name map pairs SMPL-X {smplx_name!r} with joint "
                             f"{file_name!r}, which the file lacks; its joints are: "
                             + ", ".join(j.name for j in bvh.joints))
        mapping[JOINT_INDEX[smplx_name]] = by_norm[normalise(file_name)]
        prof = f"{prof}+custom"
    missing = [r for r in REQUIRED if JOINT_INDEX[r] not in mapping]
    if missing:
        wanted = " / ".join(PROFILES[prof.split("+")[0]].get(missing[0], ["?"]))
        raise MocapError(
            f"{bvh.path}: no joint for SMPL-X {missing[0]!r} (the {prof.split('+')[0]} map "
            f"expects {wanted!r}); missing: {', '.join(missing)}. The file's joints are: "
            + ", ".join(j.name for j in bvh.joints)
            + f". Maps: {', '.join(PROFILES)}; or pass a JSON name map "
              "{\"SMPL-X joint\": \"file joint\"}")
    _check_tree(bvh, mapping)
    return prof, mapping


def _apply(table: dict[str, list[str]], by_norm: dict[str, int]) -> dict[int, int]:
    m: dict[int, int] = {}
    used: set[int] = set()
    for smplx_name, options in table.items():
        for name in options:
            i = by_norm.get(normalise(name))
            if i is not None and i not in used:
                m[JOINT_INDEX[smplx_name]] = i
                used.add(i)
                break
    return m


def _check_tree(bvh: Bvh, mapping: dict[int, int]) -> None:
    for j, f in mapping.items():
        a = PARENTS[j]
        while a >= 0 and a not in mapping:
            a = PARENTS[a]
        if a < 0:
            continue
        p = bvh.joints[f].parent
        while p >= 0 and p != mapping[a]:
            p = bvh.joints[p].parent
        if p < 0:
            raise MocapError(f"{bvh.path}:{bvh.joints[f].line}: joint {bvh.joints[f].name!r} "
                             f"(SMPL-X {JOINT_NAMES[j]!r}) is not below {bvh.joints[mapping[a]].name!r} "
                             f"(SMPL-X {JOINT_NAMES[a]!r}); fix the name map")


def detect_axes(rest: np.ndarray, mapping: dict[int, int]) -> tuple[str, str]:
    """(up, forward) of a file from its rest skeleton: up from the pelvis to the head or
    neck, left from the right hip to the left hip, snapped to the file's axes."""
    top = JOINT_INDEX["head"] if JOINT_INDEX["head"] in mapping else JOINT_INDEX["neck"]
    top = top if top in mapping else JOINT_INDEX["left_shoulder"]
    pelvis = rest[mapping[0]]
    up = _snap(rest[mapping[top]] - pelvis)
    left = rest[mapping[JOINT_INDEX["left_hip"]]] - rest[mapping[JOINT_INDEX["right_hip"]]]
    left = _snap(left - (left @ up) * up)
    if abs(left @ up) > 0.5:
        raise MocapError("cannot tell the file's axes from its rest pose (hips along the spine); "
                         "give up and forward")
    fwd = np.cross(left, up)
    name = {(0, 1.0): "x", (0, -1.0): "-x", (1, 1.0): "y", (1, -1.0): "-y", (2, 1.0): "z", (2, -1.0): "-z"}

    def spec(v):
        k = int(np.argmax(np.abs(v)))
        return name[(k, float(np.sign(v[k])))]

    return spec(up), spec(fwd)


def _scale(unit: str | float, extent_file: float, extent_smplx: float) -> tuple[float, str]:
    if isinstance(unit, int | float):
        if not np.isfinite(unit) or unit <= 0:
            raise MocapError(f"unit {unit!r}: metres per file unit must be positive")
        return float(unit), f"{unit} m"
    if unit != "auto":
        if unit not in UNITS:
            raise MocapError(f"unit {unit!r}: units are {', '.join(UNITS)}, a number "
                             "(metres per file unit) or 'auto'")
        return UNITS[unit], unit
    # auto: the unit that makes the subject 0.7..1.4 times the reference body, nearest 1
    ratio = {u: extent_file * s / extent_smplx for u, s in UNITS.items()}
    ok = {u: abs(np.log(r)) for u, r in ratio.items() if 0.7 <= r <= 1.4}
    if ok:
        u = min(ok, key=ok.get)
        return UNITS[u], u
    s = extent_smplx / extent_file
    return s, f"fitted ({s:.4g} m per unit: no common unit gives a human height)"


class BvhRetarget:
    """A file's hierarchy matched onto SMPL-X once (names, axes, unit, rest alignment);
    `convert` then maps motion rows of that hierarchy to SMPL-X poses (files and streams)."""

    def __init__(self, bvh: Bvh, names: str | dict | None = None, unit: str | float = "auto",
                 up: str | None = None, forward: str | None = None,
                 skeleton: Skeleton | None = None):
        self.bvh = bvh
        self.skeleton = skeleton or Skeleton.default()
        self.map_name, self.mapping = match_names(bvh, names)
        rest_file = bvh.rest_positions()
        if up is None or forward is None:
            up_d, fwd_d = detect_axes(rest_file, self.mapping)
            up, forward = up or up_d, forward or fwd_d
        self.up, self.forward = up, forward
        self.A = axes_matrix(up, forward)
        rest_s = self.skeleton.rest_positions()
        mapped = sorted(self.mapping)
        ext_f = float(np.ptp(rest_file[[self.mapping[j] for j in mapped]] @ self.A[1]))
        if ext_f <= 0:
            raise MocapError(f"{bvh.path}: the rest skeleton has no height (all OFFSETs zero?)")
        self.scale, self.unit = _scale(unit, ext_f, float(np.ptp(rest_s[mapped, 1])))
        self.R = rest_alignment(rest_s, rest_file @ self.A.T * self.scale, self.mapping)

    def convert(self, motion: np.ndarray) -> np.ndarray:
        """Motion rows (F, channels) of the file's hierarchy -> poses (F, 56, 3) float64."""
        g_rot, g_pos = Bvh(self.bvh.path, self.bvh.joints, self.bvh.frame_time,
                           np.atleast_2d(motion)).global_()
        F, A, m = len(g_rot), self.A, self.mapping
        world = np.empty((F, N_JOINTS, 3, 3))
        for j in range(N_JOINTS):
            world[:, j] = A @ g_rot[:, m[j]] @ A.T @ self.R[j] if j in m else world[:, PARENTS[j]]
        local = world.copy()
        for j in range(1, N_JOINTS):
            local[:, j] = np.swapaxes(world[:, PARENTS[j]], -1, -2) @ world[:, j]
        pose = np.empty((F, N_ROWS, 3))
        pose[:, :N_JOINTS] = matrix_to_axis_angle(local)
        pose[:, TRANSL_ROW] = g_pos[:, m[0]] @ A.T * self.scale
        return pose

    def info(self) -> dict:
        used = set(self.mapping.values())
        joints = self.bvh.joints
        return {"map": self.map_name, "unit": self.unit, "up": self.up, "forward": self.forward,
                "mapped": {JOINT_NAMES[j]: joints[f].name for j, f in sorted(self.mapping.items())},
                "carried_through": [j.name for i, j in enumerate(joints) if i not in used]}


def bvh_to_smplx(bvh: Bvh, names: str | dict | None = None, unit: str | float = "auto",
                 up: str | None = None, forward: str | None = None, fps: float = FPS,
                 ground: bool = True, skeleton: Skeleton | None = None) -> MocapClip:
    """The file's motion as SMPL-X poses (T, 56, 3) at `fps`; with `ground`, the root
    lifted so the first frame's feet stand on y = 0 on the project's skeleton."""
    rt = BvhRetarget(bvh, names, unit, up, forward, skeleton)
    F = len(bvh.motion)
    pose = rt.convert(bvh.motion)
    if abs(bvh.frame_time * fps - 1.0) > 1e-5:
        pose = resample(pose, np.arange(F) * bvh.frame_time, fps)
    shift = ground_shift(pose, rt.skeleton) if ground else 0.0
    pose[:, TRANSL_ROW, 1] += shift
    info = {"format": "bvh", **rt.info(), "file_fps": round(bvh.fps, 6), "file_frames": F,
            "frames": len(pose), "ground_shift_m": round(shift, 4)}
    return MocapClip(pose.astype(np.float32), fps, bvh.path, info)


def load_names(spec: str | None) -> str | dict | None:
    """A --names value: a map's name, or a JSON file {SMPL-X joint: file joint}."""
    if spec is None or not spec.lower().endswith(".json"):
        return spec
    try:
        table = json.loads(Path(spec).read_text())
    except (OSError, json.JSONDecodeError) as e:
        raise MocapError(f"{spec}: cannot read the name map ({e})") from None
    if not isinstance(table, dict) or not all(isinstance(v, str) for v in table.values()):
        raise MocapError(f"{spec}: a name map is a JSON object {{\"SMPL-X joint\": \"file joint\"}}")
    unknown = [k for k in table if k not in JOINT_INDEX]
    if unknown:
        raise MocapError(f"{spec}: {unknown[0]!r} is not an SMPL-X joint; joints are: " + ", ".join(JOINT_NAMES))
    return table


def load_bvh(path: str | Path, names: str | dict | None = None, **kw) -> MocapClip:
    return bvh_to_smplx(read_bvh(path), load_names(names) if isinstance(names, str) else names, **kw)


def smplx_to_bvh(pose: np.ndarray, fps: float = FPS, names: str = "smplx", unit: str = "m",
                 up: str = "y", forward: str | None = None, arms_down_deg: float = 0.0,
                 order: str = "ZXY", skeleton: Skeleton | None = None, file_fps: float | None = None
                 ) -> str:
    """BVH text of poses (T, 56, 3) at `fps` on the project's skeleton: joints named by
    the map `names` (joints the map lacks are left out where nothing hangs below them),
    lengths in `unit`, the given up / forward axes, the rest pose a T-pose or, with
    `arms_down_deg`, an A-pose; motion at `file_fps` (default: `fps`)."""
    pose = np.asarray(pose, dtype=np.float64)
    if pose.ndim != 3 or pose.shape[1:] != (N_ROWS, 3):
        raise MocapError(f"poses of shape {pose.shape}; expected (T, {N_ROWS}, 3)")
    skeleton = skeleton or Skeleton.default()
    forward = forward or ("-y" if up.lstrip("+-").lower() == "z" else "z")
    A = axes_matrix(up, forward)
    scale = UNITS.get(unit) if isinstance(unit, str) else float(unit)
    if scale is None:
        raise MocapError(f"unit {unit!r}: units are {', '.join(UNITS)}")
    if file_fps and abs(file_fps - fps) > 1e-9:
        pose = resample(pose, np.arange(len(pose)) / fps, file_fps)
        fps = file_fps
    table = writing_names(names)
    written = [j for j in range(N_JOINTS) if JOINT_NAMES[j] in table]
    for j in written[1:]:
        if PARENTS[j] not in written:
            raise MocapError(f"map {names!r} names {JOINT_NAMES[j]!r} but not its parent "
                             f"{JOINT_NAMES[PARENTS[j]]!r}")
    # rest alignment of the written file: the arms' subtrees lowered about the forward axis
    R = np.broadcast_to(np.eye(3), (N_JOINTS, 3, 3)).copy()
    a = np.radians(arms_down_deg)
    for side, sign in (("left", -1.0), ("right", 1.0)):
        top = JOINT_INDEX[f"{side}_shoulder"]
        for j in range(N_JOINTS):
            k = j
            while k > 0 and k != top:
                k = PARENTS[k]
            if k == top:
                R[j] = rot_z(sign * a)
    off = skeleton.offsets
    world = forward_kinematics(pose, skeleton).rotations  # (F, 55, 3, 3)
    g_file = np.einsum("ab,fjbc,jdc,de->fjae", A.T, world, R, A)  # A^T world R^T A
    joints, cols = [], []
    index = {j: k for k, j in enumerate(written)}
    rot_ch = euler_channels(order)
    leaves = {j for j in written if not any(c in index for c in CHILDREN[j])}
    for j in written:
        p = PARENTS[j]
        offset = np.zeros(3) if j == 0 else A.T @ (R[p] @ off[j]) / scale
        end = None
        if j in leaves:
            end = A.T @ (R[j] @ _tip(j, skeleton)) / scale
        if j == 0:
            local = g_file[:, 0]
            pos = pose[:, TRANSL_ROW] @ A / scale  # A^T p for each row
            cols.append(np.concatenate([pos, rotation_values(local, order)], 1))
            channels = ("Xposition", "Yposition", "Zposition", *rot_ch)
        else:
            local = np.swapaxes(g_file[:, p], -1, -2) @ g_file[:, j]
            cols.append(rotation_values(local, order))
            channels = rot_ch
        joints.append(BvhJoint(table[JOINT_NAMES[j]], index[p] if j else -1, offset, channels, 0, end))
    return format_bvh(joints, 1.0 / fps, np.concatenate(cols, 1))


def _tip(j: int, skeleton: Skeleton) -> np.ndarray:
    """Offset of a leaf's end site in the rest pose [m]."""
    name = JOINT_NAMES[j]
    if name == "head":
        return HEAD_TOP_OFFSET * skeleton.scale
    for f, length in FINGERTIP_LENGTH.items():
        if f in name:
            d = skeleton.offsets[j]
            return d / np.linalg.norm(d) * length * skeleton.scale
    d = skeleton.offsets[j]
    return d / np.linalg.norm(d) * 0.05 * skeleton.scale


def write_bvh(path: str | Path, pose: np.ndarray, **kw) -> Path:
    path = Path(path)
    path.write_text(smplx_to_bvh(pose, **kw))
    return path
