"""Mocap files onto SMPL-X: BVH (namings, rest poses, units, axes, rates) and AMASS, round
trips from the project's clips, and bad input named by file, line and joint."""

import json

import numpy as np
import pytest
from mocap_util import DEMO, angle_error, turned_clip

from controller.cli import main
from controller.clock import VirtualClock
from controller.sources import load_actor, open_source
from marrs.data.regennet import list_keys, read_clip
from marrs.errors import MocapError
from marrs.mocap.amass import read_amass, write_amass
from marrs.mocap.bvh import parse_bvh
from marrs.mocap.clip import ground_shift
from marrs.mocap.names import writing_names
from marrs.mocap.retarget import bvh_to_smplx, load_bvh, smplx_to_bvh, write_bvh
from marrs.rotations import (
    axis_angle_to_matrix,
    euler_to_matrix,
    geodesic_angle,
    matrix_to_euler,
    rot_x,
    rot_z,
)  # fmt: skip
from marrs.skeleton import JOINT_INDEX, JOINT_NAMES, REFERENCE_HEIGHT, Skeleton


@pytest.fixture(scope="module")
def clip():
    return turned_clip(45, seed=7, spread=0.6)


@pytest.mark.parametrize("order", ["XYZ", "XZY", "YXZ", "YZX", "ZXY", "ZYX"])
def test_euler_round_trip_every_order_and_gimbal_lock(order):
    rng = np.random.default_rng(0)
    ang = rng.uniform(-3.0, 3.0, (500, 3))
    ang[:, 1] = rng.uniform(-1.5, 1.5, 500)
    ang[:50, 1] = np.pi / 2 * np.sign(rng.uniform(-1, 1, 50))  # locked
    m = euler_to_matrix(ang, order)
    assert np.abs(euler_to_matrix(matrix_to_euler(m, order), order) - m).max() < 1e-12


CASES = [
    dict(),
    dict(names="mixamo", unit="cm", up="z", arms_down_deg=45.0, order="YXZ", file_fps=60.0),
    dict(names="xsens", unit="inch", up="-x", forward="y", order="XYZ", file_fps=120.0),
    dict(names="mixamo", unit="mm", up="y", forward="-z", arms_down_deg=-20.0, file_fps=24.0),
]


@pytest.mark.parametrize("kw", CASES, ids=["smplx-m-y", "mixamo-cm-zup-apose-60fps",
                                           "xsens-inch-xdown-120fps", "mixamo-mm-back-24fps"])
def test_bvh_round_trip_within_1e4_rad(clip, tmp_path, kw):
    path = write_bvh(tmp_path / "c.bvh", clip, **kw)
    got = load_bvh(path, ground=False)
    assert got.pose.dtype == np.float32 and got.pose.shape[1:] == (56, 3)
    carried = [JOINT_INDEX[n] for n in writing_names(kw.get("names", "smplx"))]
    err = angle_error(got.pose, clip)
    if kw.get("file_fps") == 24.0:  # 30 -> 24 -> 30 interpolates twice: only frames on both grids
        err = err[::5]
        assert len(got.pose) == len(clip) - 1  # the last 24 fps frame falls before the end
    else:
        assert len(got.pose) == len(clip)
        assert np.abs(got.pose[:, 55] - clip[:, 55]).max() < 1e-4
    assert err[:, carried].max() < 1e-4, JOINT_NAMES[int(err[:, carried].max(0).argmax())]
    assert got.info["map"] == kw.get("names", "smplx")
    assert got.info["unit"] == kw.get("unit", "m") and got.info["up"] == kw.get("up", "y")


def test_bvh_ground_lifts_the_feet_to_the_floor(clip, tmp_path):
    got = load_bvh(write_bvh(tmp_path / "c.bvh", clip))
    assert got.info["ground_shift_m"] == pytest.approx(ground_shift(clip), abs=1e-4)
    assert abs(ground_shift(got.pose.astype(float))) < 1e-4


def _cmu_text(extra_neck_deg=0.0, arm_deg=30.0, rename=None, frames=3):
    """A hierarchy in the layout of CMU's BVH conversions (LHipJoint, LowerBack, Neck1,
    LeftFingerBase, LThumb ...) in CMU's length unit (about 5.6 cm), T-pose, y up."""
    sk = Skeleton.default()
    off = sk.offsets / 0.056
    J = []  # (name, parent name, offset)

    def add(name, parent, o):
        J.append((name, parent, np.asarray(o, float)))

    add("Hips", None, [0, 0, 0])
    for S, s in (("Left", "left"), ("Right", "right")):
        L = S[0]
        add(f"{L}HipJoint", "Hips", off[JOINT_INDEX[f"{s}_hip"]] * 0.5)
        add(f"{S}UpLeg", f"{L}HipJoint", off[JOINT_INDEX[f"{s}_hip"]] * 0.5)
        add(f"{S}Leg", f"{S}UpLeg", off[JOINT_INDEX[f"{s}_knee"]])
        add(f"{S}Foot", f"{S}Leg", off[JOINT_INDEX[f"{s}_ankle"]])
        add(f"{S}ToeBase", f"{S}Foot", off[JOINT_INDEX[f"{s}_foot"]])
    add("LowerBack", "Hips", off[JOINT_INDEX["spine1"]])
    add("Spine", "LowerBack", off[JOINT_INDEX["spine2"]])
    add("Spine1", "Spine", off[JOINT_INDEX["spine3"]])
    add("Neck", "Spine1", off[JOINT_INDEX["neck"]])
    add("Neck1", "Neck", off[JOINT_INDEX["head"]] * 0.5)
    add("Head", "Neck1", off[JOINT_INDEX["head"]] * 0.5)
    for S, s in (("Left", "left"), ("Right", "right")):
        add(f"{S}Shoulder", "Spine1", off[JOINT_INDEX[f"{s}_collar"]])
        add(f"{S}Arm", f"{S}Shoulder", off[JOINT_INDEX[f"{s}_shoulder"]])
        add(f"{S}ForeArm", f"{S}Arm", off[JOINT_INDEX[f"{s}_elbow"]])
        add(f"{S}Hand", f"{S}ForeArm", off[JOINT_INDEX[f"{s}_wrist"]])
        add(f"{S}FingerBase", f"{S}Hand", off[JOINT_INDEX[f"{s}_middle1"]] * 0.5)
        add(f"{S}HandIndex1", f"{S}FingerBase", off[JOINT_INDEX[f"{s}_middle1"]] * 0.5)
        add(f"{S[0]}Thumb", f"{S}Hand", off[JOINT_INDEX[f"{s}_thumb1"]])
    if rename:
        J = [(rename.get(n, n), rename.get(p, p) if p else None, o) for n, p, o in J]
    names = [n for n, _, _ in J]
    lines = ["HIERARCHY"]

    def emit(i, depth):
        n, p, o = J[i]
        pad = "  " * depth
        lines.append(f"{pad}{'ROOT' if p is None else 'JOINT'} {n}")
        lines.append(pad + "{")
        lines.append(f"{pad}  OFFSET {o[0]:.6f} {o[1]:.6f} {o[2]:.6f}")
        ch = "6 Xposition Yposition Zposition Zrotation Yrotation Xrotation" if p is None else \
            "3 Zrotation Yrotation Xrotation"
        lines.append(f"{pad}  CHANNELS {ch}")
        kids = [k for k, (_, q, _) in enumerate(J) if q == n]
        for k in kids:
            emit(k, depth + 1)
        if not kids:
            lines.extend([f"{pad}  End Site", f"{pad}  {{", f"{pad}    OFFSET 0 1 0", f"{pad}  }}"])
        lines.append(pad + "}")

    emit(0, 0)
    order = []

    def walk(i):
        order.append(i)
        for k, (_, q, _) in enumerate(J):
            if q == J[i][0]:
                walk(k)

    walk(0)
    row = []
    for i in order:
        n = J[i][0]
        vals = [0.0, 0.0, 0.0]
        if n == "LeftArm":
            vals = [arm_deg, 0.0, 0.0]  # Z first
        if n == "Neck1":
            vals = [0.0, extra_neck_deg, 0.0]  # Y
        row += ([0.0, 16.5, 0.0] if i == 0 else []) + vals
    lines += ["MOTION", f"Frames: {frames}", "Frame Time: 0.008333"]
    lines += [" ".join(f"{v:.4f}" for v in row)] * frames
    return "\n".join(lines) + "\n", names


def test_cmu_layout_is_recognised_and_extra_bones_carried_through():
    text, _ = _cmu_text(extra_neck_deg=20.0, frames=12)
    got = bvh_to_smplx(parse_bvh(text, "cmu.bvh"), ground=False)
    assert got.info["map"] == "cmu"
    assert {"LHipJoint", "RHipJoint", "Neck1", "LeftFingerBase"} <= set(got.info["carried_through"])
    assert got.info["unit"].startswith("fitted")  # CMU's unit is none of m, cm, mm, inch
    assert len(got.pose) == 3  # 12 frames at 120 fps -> 3 at 30
    R = axis_angle_to_matrix(got.pose[0].astype(float))
    assert geodesic_angle(R[JOINT_INDEX["left_shoulder"]], rot_z(np.radians(30.0))) < 1e-4
    # Neck1 sits between neck and head: its turn shows up in the head's rotation
    assert np.degrees(np.linalg.norm(got.pose[0, JOINT_INDEX["head"]])) == pytest.approx(20.0, abs=1e-3)
    for j in ("pelvis", "left_elbow", "right_shoulder", "left_hip", "spine3"):
        assert np.linalg.norm(got.pose[0, JOINT_INDEX[j]]) < 1e-5
    # the subject is scaled onto the reference body (root at 16.5 CMU units ~ 0.92 m)
    assert 0.5 < got.pose[0, 55, 1] < 1.5


def _bvh(tmp_path, clip, name="bad.bvh", **kw):
    return tmp_path / name, smplx_to_bvh(clip[:4], **kw)


def test_bad_bvh_names_file_line_and_joint(clip, tmp_path):
    p, text = _bvh(tmp_path, clip)
    lines = text.splitlines()
    motion = lines.index("MOTION")

    def fails(new_text, *needles):
        p.write_text(new_text)
        with pytest.raises(MocapError) as e:
            load_bvh(p)
        for n in needles:
            assert n in str(e.value), str(e.value)
        return str(e.value)

    # a frame short of the last joint's channels
    short = lines[:]
    short[motion + 4] = " ".join(short[motion + 4].split()[:-2])
    fails("\n".join(short), f"{p}:{motion + 5}:", "frame 1", "right_thumb3", "Xrotation")
    # NaN in a channel
    nan = lines[:]
    vals = nan[motion + 3].split()
    vals[3] = "nan"
    nan[motion + 3] = " ".join(vals)
    fails("\n".join(nan), f"{p}:{motion + 4}:", "pelvis", "Zrotation", "nan")
    # a joint without CHANNELS
    at = next(i for i, line in enumerate(lines) if "JOINT left_elbow" in line)
    no_ch = [line for i, line in enumerate(lines) if i != at + 3]
    fails("\n".join(no_ch), f"{p}:{at + 1}:", "'left_elbow'", "CHANNELS")
    # a channel count larger than the channels listed
    more = lines[:]
    more[at + 3] = more[at + 3].replace("CHANNELS 3", "CHANNELS 4")
    fails("\n".join(more), "'left_elbow'", "declares 4 channels")
    # truncated: fewer frame lines than Frames:
    fails("\n".join(lines[:-2]), "truncated", "Frames: 4", "only 2")
    # no motion, no frame time
    fails("\n".join(lines[:motion]), "no MOTION")
    zero = lines[:]
    zero[motion + 2] = "Frame Time: 0"
    fails("\n".join(zero), f"{p}:{motion + 3}:", "Frame Time")
    # a joint the map needs is absent: the SMPL-X joint and the file's joints are named
    renamed = text.replace("left_elbow", "LElbowThing")
    msg = fails(renamed, "'left_elbow'", "LElbowThing", "name map")
    assert "maps:" in msg.lower()


def test_custom_name_map_from_json(tmp_path, clip):
    text = smplx_to_bvh(clip[:4]).replace("left_elbow", "LElbowThing")
    p = tmp_path / "custom.bvh"
    p.write_text(text)
    names = tmp_path / "names.json"
    names.write_text(json.dumps({"left_elbow": "LElbowThing"}))
    got = load_bvh(p, names=str(names), ground=False)
    assert got.info["map"] == "smplx+custom"
    assert angle_error(got.pose, clip).max() < 1e-4
    names.write_text(json.dumps({"left_elbo": "LElbowThing"}))  # a key SMPL-X lacks: the JSON file named
    with pytest.raises(MocapError, match=r"names\.json: 'left_elbo' is not an SMPL-X joint"):
        load_bvh(p, names=str(names))
    names.write_text(json.dumps({"left_elbow": "Nowhere"}))
    with pytest.raises(MocapError, match="'Nowhere', which the file lacks"):
        load_bvh(p, names=str(names))


@pytest.mark.parametrize("file_fps", [30.0, 120.0])
def test_amass_round_trip(clip, tmp_path, file_fps):
    path = write_amass(tmp_path / "c.npz", clip, file_fps=file_fps)
    got = read_amass(path, ground=False)
    assert len(got.pose) == len(clip)
    assert angle_error(got.pose, clip).max() < 1e-4
    assert np.abs(got.pose[:, 55] - clip[:, 55]).max() < 1e-5
    assert got.info["body_model"] == "SMPL-X" and got.info["file_fps"] == file_fps


def test_amass_z_up_becomes_y_up(tmp_path):
    """An AMASS subject standing in its z-up world (root orientation +90 deg about x)
    stands upright here with no root rotation; trans (x, y, z) -> (x, z, -y)."""
    T = 4
    poses = np.zeros((T, 156))  # SMPL-H width: 22 body + 30 finger joints
    poses[:, 0] = np.pi / 2
    poses[:, 22 * 3 + 2] = 0.3  # the first finger joint (left_index1) about z
    trans = np.tile([1.0, 2.0, 3.0], (T, 1))
    p = tmp_path / "smplh.npz"
    np.savez(p, poses=poses, trans=trans, mocap_framerate=np.array(30.0), gender=np.array("male"))
    got = read_amass(p, ground=False)
    assert np.abs(got.pose[:, 0]).max() < 1e-6
    np.testing.assert_allclose(got.pose[:, 55], np.tile([1.0, 3.0, -2.0], (T, 1)), atol=1e-6)
    assert got.pose[0, JOINT_INDEX["left_index1"], 2] == pytest.approx(0.3)
    assert got.info["body_model"] == "SMPL-H"
    # an upright rest pose: the head is above the pelvis in y
    from marrs.kinematics import forward_kinematics
    pos = forward_kinematics(got.pose[0].astype(float)).positions
    assert pos[JOINT_INDEX["head"], 1] - pos[0, 1] > 0.4


def test_bad_amass_files_name_the_field(tmp_path):
    p = tmp_path / "bad.npz"
    np.savez(p, poses=np.zeros((3, 165)), trans=np.zeros((3, 3)))
    with pytest.raises(MocapError, match="mocap_frame_rate"):
        read_amass(p)
    np.savez(p, poses=np.zeros((3, 100)), trans=np.zeros((3, 3)), mocap_frame_rate=60.0)
    with pytest.raises(MocapError, match=r"\(T, 165\) SMPL-X"):
        read_amass(p)
    poses = np.zeros((3, 165))
    poses[2, 7] = np.nan
    np.savez(p, poses=poses, trans=np.zeros((3, 3)), mocap_frame_rate=60.0)
    with pytest.raises(MocapError, match="'poses' frame 2 column 7 is nan"):
        read_amass(p)
    p.write_bytes(b"PK\x03\x04 truncated")
    with pytest.raises(MocapError, match="not a readable .npz"):
        read_amass(p)


def test_mocap_files_are_actor_sources(clip, tmp_path):
    bvh = write_bvh(tmp_path / "walk.bvh", clip, names="mixamo", unit="cm", up="z")
    actor, parts = load_actor(f"{bvh}?names=mixamo&unit=cm&ground=false")
    assert actor.shape == (len(clip), 56, 3) and parts == [("walk", len(clip))]
    assert angle_error(actor, clip)[:, [JOINT_INDEX[n] for n in writing_names("mixamo")]].max() < 1e-4
    with pytest.raises(MocapError, match="unknown mocap option 'colour'"):
        load_actor(f"{bvh}?colour=red")
    npz = write_amass(tmp_path / "walk.npz", clip, file_fps=60.0)
    src = open_source(str(npz), VirtualClock())
    frames = []
    while not src.ended:
        frames += src.poll(1.0)
    assert len(frames) == len(clip)
    assert angle_error(np.array([f.pose for f in frames]), clip).max() < 1e-4


def test_dataset_to_mocap_and_from_mocap(tmp_path, capsys):
    key = list_keys(DEMO)[0]
    src = read_clip(DEMO, key)
    bvh, npz, out = tmp_path / "a.bvh", tmp_path / "r.npz", tmp_path / "xsub.train.h5"
    assert main(["dataset", "to-mocap", DEMO, "--out", str(bvh), "--names", "xsens", "--unit", "cm",
                 "--up", "z", "--arms-down", "30", "--fps", "60"]) == 0
    assert main(["dataset", "to-mocap", DEMO, "--person", "reactor", "--out", str(npz), "--fps", "120"]) == 0
    assert main(["dataset", "from-mocap", "--actor", str(bvh), "--reactor", str(npz), "--key", key,
                 "--out", str(out), "--no-ground"]) == 0
    got = read_clip(out, key)
    carried = [JOINT_INDEX[n] for n in writing_names("xsens")]
    assert angle_error(got.actor, src.actor)[:, carried].max() < 1e-4
    assert angle_error(got.reactor, src.reactor).max() < 1e-4
    assert np.abs(got.reactor[:, 55] - src.reactor[:, 55]).max() < 1e-4
    capsys.readouterr()
    assert main(["dataset", "from-mocap", "--actor", str(bvh), "--reactor", str(npz), "--key", key,
                 "--out", str(out)]) == 2
    assert "already has a clip" in capsys.readouterr().err
    assert main(["dataset", "from-mocap", "--actor", str(bvh), "--reactor", str(npz), "--key", "nolabel",
                 "--out", str(out)]) == 2
    assert "has no label" in capsys.readouterr().err


def test_reference_height_of_the_bvh_skeleton(clip, tmp_path):
    """A file in a unit none of the common ones fit is scaled onto the reference body."""
    got = load_bvh(write_bvh(tmp_path / "c.bvh", clip, unit=0.037), ground=False)
    assert got.info["unit"].startswith("fitted")
    assert np.abs(got.pose[:, 55] - clip[:, 55]).max() < 1e-3
    assert REFERENCE_HEIGHT == pytest.approx(Skeleton.default().height, abs=0.05)


def test_a_pose_twist_comes_down_the_arm(clip, tmp_path):
    """With the arms lowered at rest, the thumb (one child, off the arm's axis) keeps the
    arm's twist: its rotation matches, not just its bone direction."""
    got = load_bvh(write_bvh(tmp_path / "a.bvh", clip, arms_down_deg=60.0, order="ZYX"), ground=False)
    err = angle_error(got.pose, clip)
    assert err[:, JOINT_INDEX["left_thumb2"]].max() < 1e-4
    assert err[:, JOINT_INDEX["right_thumb1"]].max() < 1e-4
    assert rot_x(0.0).shape == (3, 3)


def test_mocap_imports_numpy_only():
    """A capture process imports the fit without torch (or h5py, or any project package
    downstream of marrs)."""
    import subprocess
    import sys

    code = ("import sys, marrs.mocap.retarget, marrs.mocap.amass, marrs.mocap.files; "
            "bad = [m for m in ('torch', 'h5py', 'retarget', 'controller', 'sim') if m in sys.modules]; "
            "print(bad); sys.exit(1 if bad else 0)")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert r.returncode == 0, r.stdout + r.stderr
