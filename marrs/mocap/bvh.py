"""BVH files: read the hierarchy and motion (every error names the file and line), write an
SMPL-X clip as BVH.

A BVH joint's rotation is the product of its rotation channels in the order listed
(degrees); position channels replace its OFFSET. `read_bvh` keeps the file as it is;
`marrs.mocap.retarget.bvh_to_smplx` maps it onto SMPL-X.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from marrs.errors import MocapError
from marrs.rotations import matrix_to_euler, rot_x, rot_y, rot_z

_AXIS_ROT = {"X": rot_x, "Y": rot_y, "Z": rot_z}
CHANNELS = ("Xposition", "Yposition", "Zposition", "Xrotation", "Yrotation", "Zrotation")


@dataclass(frozen=True)
class BvhJoint:
    name: str
    parent: int  # -1 for a root
    offset: np.ndarray  # (3,) in the file's unit
    channels: tuple[str, ...]
    line: int  # where the joint is declared
    end: np.ndarray | None = None  # End Site offset, for a leaf


@dataclass(frozen=True)
class Bvh:
    path: str
    joints: tuple[BvhJoint, ...]
    frame_time: float  # [s]
    motion: np.ndarray  # (F, channels) float64, as in the file (degrees, file unit)

    @property
    def fps(self) -> float:
        return 1.0 / self.frame_time

    def index(self, name: str) -> int:
        for i, j in enumerate(self.joints):
            if j.name == name:
                return i
        raise MocapError(f"{self.path}: no joint {name!r}; joints are: "
                         + ", ".join(j.name for j in self.joints))

    def channel_start(self) -> list[int]:
        out, c = [], 0
        for j in self.joints:
            out.append(c)
            c += len(j.channels)
        return out

    def local(self) -> tuple[np.ndarray, np.ndarray]:
        """Per frame and joint: local rotations (F, J, 3, 3) and local translations (F, J, 3)
        (the OFFSET, or the position channels where the joint has them)."""
        F, J = len(self.motion), len(self.joints)
        rot = np.broadcast_to(np.eye(3), (F, J, 3, 3)).copy()
        trans = np.empty((F, J, 3))
        for ji, (joint, c0) in enumerate(zip(self.joints, self.channel_start(), strict=True)):
            trans[:, ji] = joint.offset
            for k, ch in enumerate(joint.channels):
                values = self.motion[:, c0 + k]
                if ch.endswith("position"):
                    trans[:, ji, "XYZ".index(ch[0])] = values
                else:  # rotations compose in the order listed
                    rot[:, ji] = rot[:, ji] @ _AXIS_ROT[ch[0]](np.radians(values))
        return rot, trans

    def global_(self) -> tuple[np.ndarray, np.ndarray]:
        """World rotations (F, J, 3, 3) and positions (F, J, 3) [file unit] of every joint."""
        rot, trans = self.local()
        g_rot, g_pos = np.empty_like(rot), np.empty_like(trans)
        for ji, joint in enumerate(self.joints):
            p = joint.parent
            if p < 0:
                g_rot[:, ji], g_pos[:, ji] = rot[:, ji], trans[:, ji]
            else:
                g_rot[:, ji] = g_rot[:, p] @ rot[:, ji]
                g_pos[:, ji] = g_pos[:, p] + np.einsum("fab,fb->fa", g_rot[:, p], trans[:, ji])
        return g_rot, g_pos

    def rest_positions(self) -> np.ndarray:
        """Joint positions (J, 3) with every rotation zero, from the OFFSETs [file unit]."""
        pos = np.zeros((len(self.joints), 3))
        for ji, joint in enumerate(self.joints):
            pos[ji] = joint.offset + (pos[joint.parent] if joint.parent >= 0 else 0.0)
        return pos

    def rest_end_positions(self) -> np.ndarray:
        """End Site positions (n, 3) in the rest pose [file unit]."""
        pos = self.rest_positions()
        ends = [pos[i] + j.end for i, j in enumerate(self.joints) if j.end is not None]
        return np.array(ends).reshape(-1, 3)


class _Tokens:
    def __init__(self, path: str, lines: list[str]):
        self.path = path
        self.items: list[tuple[str, int]] = [
            (tok, n) for n, line in enumerate(lines, 1) for tok in line.split()]
        self.i = 0

    def error(self, msg: str, line: int | None = None) -> MocapError:
        if line is None:
            line = self.items[min(self.i, len(self.items) - 1)][1] if self.items else 1
        return MocapError(f"{self.path}:{line}: {msg}")

    def peek(self) -> str | None:
        return self.items[self.i][0] if self.i < len(self.items) else None

    def line(self) -> int:
        return self.items[min(self.i, len(self.items) - 1)][1] if self.items else 1

    def next(self, what: str) -> str:
        if self.i >= len(self.items):
            raise self.error(f"the file ends where {what} was expected")
        tok = self.items[self.i][0]
        self.i += 1
        return tok

    def expect(self, word: str) -> None:
        line = self.line()
        tok = self.next(repr(word))
        if tok != word:
            raise self.error(f"expected {word!r}, found {tok!r}", line)

    def number(self, what: str) -> float:
        line = self.line()
        tok = self.next(what)
        try:
            v = float(tok)
        except ValueError:
            raise self.error(f"{what}: {tok!r} is not a number", line) from None
        if not math.isfinite(v):
            raise self.error(f"{what} is {tok}", line)
        return v


def read_bvh(path: str | Path) -> Bvh:
    """Parse a BVH file; a MocapError names the file, the line and the joint at fault."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8", errors="replace")
    except OSError as e:
        raise MocapError(f"{path}: cannot read ({e.strerror or e})") from None
    return parse_bvh(text, str(path))


def parse_bvh(text: str, path: str = "<bvh>") -> Bvh:
    lines = text.splitlines()
    try:
        motion_at = next(i for i, line in enumerate(lines) if line.strip().upper().startswith("MOTION"))
    except StopIteration:
        raise MocapError(f"{path}: no MOTION section") from None
    tok = _Tokens(path, lines[:motion_at])
    tok.expect("HIERARCHY")
    joints: list[BvhJoint] = []
    while tok.peek() is not None:
        if tok.peek() != "ROOT":
            raise tok.error(f"expected ROOT, found {tok.peek()!r}")
        tok.next("ROOT")
        _joint(tok, joints, -1)
    if not joints:
        raise MocapError(f"{path}:{motion_at}: the HIERARCHY declares no joint")
    seen: dict[str, int] = {}
    for j in joints:
        if j.name in seen:
            raise MocapError(f"{path}:{j.line}: joint {j.name!r} is declared twice "
                             f"(first on line {seen[j.name]})")
        seen[j.name] = j.line
    frames, frame_time, motion = _motion(path, lines, motion_at, joints)
    return Bvh(path, tuple(joints), frame_time, motion)


def _joint(tok: _Tokens, joints: list[BvhJoint], parent: int) -> None:
    line = tok.line()
    name = tok.next("a joint name")
    if name == "{":
        raise tok.error("a joint has no name", line)
    tok.expect("{")
    tok.expect("OFFSET")
    offset = np.array([tok.number(f"OFFSET {a} of joint {name!r}") for a in "xyz"])
    if tok.peek() != "CHANNELS":
        raise tok.error(f"joint {name!r} has no CHANNELS line (found {tok.peek()!r} on line "
                        f"{tok.line()} after its OFFSET)", line)
    tok.next("CHANNELS")
    cline = tok.line()
    count_tok = tok.next(f"the channel count of joint {name!r}")
    if not count_tok.isdigit() or int(count_tok) > 6:
        raise tok.error(f"joint {name!r}: channel count {count_tok!r}; expected 0..6", cline)
    channels = []
    for k in range(int(count_tok)):
        ch_line = tok.line()
        ch = tok.peek()
        if ch not in CHANNELS:
            raise tok.error(f"joint {name!r} declares {count_tok} channels but channel {k + 1} is "
                            f"{ch!r}; channels are: {', '.join(CHANNELS)}", ch_line)
        channels.append(tok.next("a channel"))
    if len(set(channels)) != len(channels):
        raise tok.error(f"joint {name!r} lists a channel twice: {' '.join(channels)}", cline)
    me = len(joints)
    joints.append(BvhJoint(name, parent, offset, tuple(channels), line))
    while True:
        word = tok.peek()
        if word == "}":
            tok.next("}")
            return
        if word == "JOINT":
            tok.next("JOINT")
            _joint(tok, joints, me)
        elif word == "End":
            tok.next("End")
            tok.expect("Site")
            tok.expect("{")
            tok.expect("OFFSET")
            end = np.array([tok.number(f"End Site OFFSET {a} of joint {name!r}") for a in "xyz"])
            tok.expect("}")
            j = joints[me]
            joints[me] = BvhJoint(j.name, j.parent, j.offset, j.channels, j.line, end)
        elif word is None:
            raise tok.error(f"the hierarchy ends inside joint {name!r} (line {line}): a '}}' is missing")
        else:
            raise tok.error(f"in joint {name!r}: expected JOINT, End Site or '}}', found {word!r}")


def _header_value(path: str, lines: list[str], n: int, key: str) -> str:
    if n >= len(lines):
        raise MocapError(f"{path}:{n + 1}: the file ends where {key!r} was expected")
    line = lines[n].strip()
    if not line.lower().startswith(key.lower()):
        raise MocapError(f"{path}:{n + 1}: expected {key!r}, found {line[:40]!r}")
    return line[len(key):].strip()


def _motion(path: str, lines: list[str], motion_at: int, joints: list[BvhJoint]):
    n_frames_s = _header_value(path, lines, motion_at + 1, "Frames:")
    ft_s = _header_value(path, lines, motion_at + 2, "Frame Time:")
    try:
        frames = int(n_frames_s)
        frame_time = float(ft_s)
    except ValueError:
        raise MocapError(f"{path}:{motion_at + 2}: Frames {n_frames_s!r} / Frame Time {ft_s!r} "
                         "are not numbers") from None
    if frames < 1:
        raise MocapError(f"{path}:{motion_at + 2}: Frames: {frames}; a clip needs at least one")
    if not math.isfinite(frame_time) or not 1e-4 <= frame_time <= 1.0:
        raise MocapError(f"{path}:{motion_at + 3}: Frame Time {ft_s} s is outside 0.0001..1 s")
    owner = [(j.name, ch) for j in joints for ch in j.channels]
    n_ch = len(owner)
    data = [(n + 1, line) for n, line in enumerate(lines[motion_at + 3:], motion_at + 3) if line.strip()]
    if len(data) < frames:
        last = data[-1][0] if data else motion_at + 3
        raise MocapError(f"{path}:{last}: truncated: 'Frames: {frames}' but only {len(data)} frame "
                         "lines follow")
    motion = np.empty((frames, n_ch))
    for f, (lineno, line) in enumerate(data[:frames]):
        vals = line.split()
        if len(vals) != n_ch:
            short = owner[len(vals)] if len(vals) < n_ch else None
            what = (f"the first missing one is joint {short[0]!r} {short[1]}" if short
                    else f"{len(vals) - n_ch} too many")
            raise MocapError(f"{path}:{lineno}: frame {f} has {len(vals)} values, the hierarchy "
                             f"declares {n_ch} channels ({what})")
        try:
            row = np.array([float(v) for v in vals])
        except ValueError:
            bad = next(k for k, v in enumerate(vals) if not is_number(v))
            raise MocapError(f"{path}:{lineno}: frame {f}: joint {owner[bad][0]!r} {owner[bad][1]} "
                             f"is {vals[bad]!r}, not a number") from None
        if not np.isfinite(row).all():
            bad = int(np.argwhere(~np.isfinite(row))[0][0])
            raise MocapError(f"{path}:{lineno}: frame {f}: joint {owner[bad][0]!r} {owner[bad][1]} "
                             f"is {vals[bad]}")
        motion[f] = row
    return frames, frame_time, motion


def is_number(s: str) -> bool:
    try:
        float(s)
        return True
    except ValueError:
        return False


def format_bvh(joints: list[BvhJoint], frame_time: float, motion: np.ndarray) -> str:
    """The text of a BVH file (angles in degrees, 6 decimals). `motion` holds the joints'
    channels in the order of `joints`; the file lists them depth first, as its hierarchy."""
    children: dict[int, list[int]] = {}
    for i, j in enumerate(joints):
        children.setdefault(j.parent, []).append(i)
    out = ["HIERARCHY"]
    starts = np.cumsum([0] + [len(j.channels) for j in joints])
    columns: list[int] = []

    def emit(i: int, depth: int) -> None:
        j, pad = joints[i], "  " * depth
        columns.extend(range(starts[i], starts[i + 1]))
        out.append(f"{pad}{'ROOT' if j.parent < 0 else 'JOINT'} {j.name}")
        out.append(pad + "{")
        out.append(f"{pad}  OFFSET {' '.join(f'{v:.6f}' for v in j.offset)}")
        out.append(f"{pad}  CHANNELS {len(j.channels)} {' '.join(j.channels)}".rstrip())
        for c in children.get(i, []):
            emit(c, depth + 1)
        if j.end is not None:
            out.extend([f"{pad}  End Site", f"{pad}  {{",
                        f"{pad}    OFFSET {' '.join(f'{v:.6f}' for v in j.end)}", f"{pad}  }}"])
        out.append(pad + "}")

    for r in children.get(-1, []):
        emit(r, 0)
    out += ["MOTION", f"Frames: {len(motion)}", f"Frame Time: {frame_time:.8f}"]
    out += [" ".join(f"{v:.6f}" for v in row) for row in np.asarray(motion)[:, columns]]
    return "\n".join(out) + "\n"


def euler_channels(order: str) -> tuple[str, ...]:
    return tuple(f"{a}rotation" for a in order.upper())


def rotation_values(rot: np.ndarray, order: str) -> np.ndarray:
    """Rotation matrices (..., 3, 3) -> the channel values (..., 3) [deg] in `order`."""
    return np.degrees(matrix_to_euler(rot, order))
