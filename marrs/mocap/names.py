"""Joint-name maps from the skeletons of mocap exports to SMPL-X joints.

Each map gives, per SMPL-X joint, the names that joint goes by in one family of exports,
first choice first. Names are compared normalised: lower case, a namespace prefix such as
"mixamorig:" dropped, only letters and digits kept ("Left_Up-Leg" == "leftupleg").
Joints of a file that no SMPL-X joint claims (CMU's LHipJoint, a fourth spine bone) are
carried through: their rotations end up in the next mapped joint below them.
"""

from __future__ import annotations

import re

from marrs.errors import MocapError
from marrs.skeleton import FINGERS, JOINT_NAMES

# SMPL-X joints a body must have for a fit; every other joint may be missing (its rotation
# is then the identity relative to its parent).
REQUIRED: tuple[str, ...] = tuple(
    f"{s}_{j}" for s in ("left", "right")
    for j in ("hip", "knee", "ankle", "shoulder", "elbow", "wrist")) + ("pelvis",)


def normalise(name: str) -> str:
    return re.sub(r"[^a-z0-9]", "", name.rsplit(":", 1)[-1].lower())


def _sided(table: dict[str, list[str]]) -> dict[str, list[str]]:
    """Expand {"{s}_knee": ["{S}Leg"]} to both sides ({S} = Left/Right, {s} = left/right,
    {L} = L/R)."""
    out: dict[str, list[str]] = {}
    for joint, names in table.items():
        if "{s}" not in joint:
            out[joint] = names
            continue
        for s, S, L in (("left", "Left", "L"), ("right", "Right", "R")):
            out[joint.format(s=s)] = [n.format(S=S, L=L) for n in names]
    return out


def _fingers(fmt: str, thumb: tuple[str, str, str] | None = None) -> dict[str, list[str]]:
    """Finger joints 1..3 named `fmt.format(S=side, F=Finger, n=1..3)`."""
    out = {}
    for f in FINGERS:
        for n in (1, 2, 3):
            out[f"{{s}}_{f}{n}"] = [fmt.format(S="{S}", F=f.capitalize(), n=n)]
    if thumb:
        for n, name in enumerate(thumb, 1):
            out[f"{{s}}_thumb{n}"] = [name]
    return out


_MIXAMO_LIMBS = {
    "pelvis": ["Hips"],
    "{s}_hip": ["{S}UpLeg"], "{s}_knee": ["{S}Leg"], "{s}_ankle": ["{S}Foot"],
    "{s}_foot": ["{S}ToeBase", "{S}Toe"],
    "neck": ["Neck"], "head": ["Head"],
    "{s}_collar": ["{S}Shoulder"], "{s}_shoulder": ["{S}Arm"], "{s}_elbow": ["{S}ForeArm"],
    "{s}_wrist": ["{S}Hand"],
}  # fmt: skip

PROFILES: dict[str, dict[str, list[str]]] = {
    # This project's own BVH (reactor dataset to-mocap): the SMPL-X names.
    "smplx": {n: [n] for n in JOINT_NAMES},
    # Mixamo ("mixamorig:" prefix) and Noitom Axis Neuron / Axis Studio: Spine..Spine2 up
    # the back (Noitom's Spine3 and Neck1 are carried through), the InHand bones carried
    # into the fingers.
    "mixamo": _sided({**_MIXAMO_LIMBS, "spine1": ["Spine"], "spine2": ["Spine1"],
                      "spine3": ["Spine2"], **_fingers("{S}Hand{F}{n}")}),
    # CMU's BVH conversions: LHipJoint / RHipJoint and Neck1 carried through; LowerBack,
    # Spine, Spine1 up the back; a single index bone and LThumb / RThumb.
    "cmu": _sided({**_MIXAMO_LIMBS, "spine1": ["LowerBack"], "spine2": ["Spine"],
                   "spine3": ["Spine1"], "{s}_index1": ["{S}HandIndex1"],
                   "{s}_thumb1": ["{L}Thumb"]}),
    # Xsens MVN: the BVH export's names (Chest..Chest4, Collar/Shoulder/Elbow/Wrist,
    # Hip/Knee/Ankle/Toe) and the segment names (L5..T8, UpperArm, UpperLeg, ...), with
    # the glove segments (First = thumb .. Fifth = little finger; MC/PP/MP/DP phalanges).
    "xsens": _sided({
        "pelvis": ["Hips", "Pelvis"],
        "{s}_hip": ["{S}UpperLeg", "{S}Hip"], "{s}_knee": ["{S}LowerLeg", "{S}Knee"],
        "{s}_ankle": ["{S}Foot", "{S}Ankle"], "{s}_foot": ["{S}Toe"],
        "spine1": ["Chest", "L5"], "spine2": ["Chest2", "T12"], "spine3": ["Chest4", "T8"],
        "neck": ["Neck"], "head": ["Head"],
        "{s}_collar": ["{S}Collar", "{S}Shoulder"], "{s}_shoulder": ["{S}UpperArm", "{S}Shoulder"],
        "{s}_elbow": ["{S}ForeArm", "{S}Elbow"], "{s}_wrist": ["{S}Hand", "{S}Wrist"],
        "{s}_thumb1": ["{S}FirstMC"], "{s}_thumb2": ["{S}FirstPP"], "{s}_thumb3": ["{S}FirstDP"],
        **{f"{{s}}_{f}{n}": [f"{{S}}{o}{p}"]
           for f, o in (("index", "Second"), ("middle", "Third"), ("ring", "Fourth"),
                        ("pinky", "Fifth"))
           for n, p in ((1, "PP"), (2, "MP"), (3, "DP"))},
    }),
}  # fmt: skip


ALIASES = {"noitom": "mixamo", "axis": "mixamo"}


def profile(name: str) -> str:
    """A map's name (aliases resolved); the error lists the maps."""
    name = ALIASES.get(name.lower(), name.lower())
    if name not in PROFILES:
        raise MocapError(f"unknown name map {name!r}; maps are: {', '.join([*PROFILES, *ALIASES])}")
    return name


def writing_names(profile_name: str) -> dict[str, str]:
    """SMPL-X joint -> the name a file of the map gives it (first choice)."""
    profile_name = profile(profile_name)
    prefix = "mixamorig:" if profile_name == "mixamo" else ""
    return {j: prefix + names[0] for j, names in PROFILES[profile_name].items()}
