"""Action labels from clip keys, and the train/test file pairing rule (ReGenNet's).

NTU120-AS keys carry `...A0xx...`: the label is the 3 digits after the last "A", minus 1.
Chi3D-AS keys end in `..._N`: the label is the integer after the last "_".
"""

from __future__ import annotations

import re
from pathlib import Path

from marrs.errors import DataError

# NTU RGB+D 120 action names for the codes the project meets (1-based codes).
NTU_ACTIONS: dict[int, str] = {
    23: "hand waving", 35: "nod head/bow",
    50: "punching/slapping other person", 51: "kicking other person",
    52: "pushing other person", 53: "pat on back of other person",
    54: "point finger at the other person", 55: "hugging other person",
    56: "giving something to other person", 57: "touch other person's pocket",
    58: "handshaking", 59: "walking towards each other", 60: "walking apart from each other",
    106: "hit other person with something", 107: "wield knife towards other person",
    108: "knock over other person", 109: "grab other person's stuff",
    110: "shoot at other person with a gun", 111: "step on foot", 112: "high-five",
    113: "cheers and drink", 114: "carry something with other person",
    115: "take a photo of other person", 116: "follow other person",
    117: "whisper in other person's ear", 118: "exchange things with other person",
    119: "support somebody with hand", 120: "finger-guessing game",
}  # fmt: skip
CHI3D_ACTIONS = ("Grab", "Handshake", "Hit", "HoldingHands", "Hug", "Kick", "Posing", "Push")

_NTU = re.compile(r"A(\d{3})(?!.*A\d{3})")
_CHI3D = re.compile(r"_(\d+)$")


def key_style(key: str, where: str = "") -> str:
    """'ntu' or 'chi3d'; raises DataError for keys of neither style (`where`, e.g. the
    file's path, prefixes the message)."""
    if _NTU.search(key):
        return "ntu"
    if _CHI3D.search(key):
        return "chi3d"
    raise DataError(
        f"{where + ': ' if where else ''}clip key {key!r} has no label: expected an NTU key with 'A' + 3 digits "
        f"(e.g. 'S001C001P001R001A058') or a Chi3D key ending in '_' + an integer (e.g. 's02_Hug_4')")


N_NTU_CLASSES = 120  # NTU RGB+D 120: action codes A001..A120


def parse_label(key: str, where: str = "") -> int:
    """The integer label ReGenNet derives from a clip key; a label outside its dataset's
    classes (NTU A001..A120, Chi3D 0..7) is a DataError naming the valid ones."""
    pre = where + ": " if where else ""
    if key_style(key, where) == "ntu":
        code = int(_NTU.search(key).group(1))
        if not 1 <= code <= N_NTU_CLASSES:
            raise DataError(f"{pre}clip key {key!r}: action code A{code:03d} is not an NTU120 class "
                            f"(A001..A{N_NTU_CLASSES:03d})")
        return code - 1
    label = int(_CHI3D.search(key).group(1))
    if not 0 <= label < len(CHI3D_ACTIONS):
        raise DataError(f"{pre}clip key {key!r}: label {label} is not a Chi3D class; the classes are "
                        + ", ".join(f"{i} {n}" for i, n in enumerate(CHI3D_ACTIONS)))
    return label


def label_name(label: int, style: str) -> str:
    if style == "ntu":
        return NTU_ACTIONS.get(label + 1, f"A{label + 1:03d}")
    return CHI3D_ACTIONS[label] if 0 <= label < len(CHI3D_ACTIONS) else str(label)


def ntu_subject(key: str) -> int | None:
    """The performer id `Pxxx` of an NTU-style key, or None."""
    m = re.search(r"P(\d{3})", key)
    return int(m.group(1)) if m else None


def test_path(train_path: str | Path) -> Path:
    """ReGenNet's pairing rule: the test file is the train path with 'train' -> 'test'."""
    p = Path(train_path)
    if "train" not in p.name:
        raise DataError(f"{p}: a training file's name must contain 'train' (e.g. xsub.train.h5) "
                        "so that its test file can be found by replacing it with 'test'")
    return p.with_name(p.name.replace("train", "test"))
