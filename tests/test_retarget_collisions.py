"""Self-collisions of the real robots: the G1's hands off its hips with the arms hanging
(the body map's arm_abduction and the IK's collision avoidance), its Dex3 fist closed
round the thumb without passing through it, the T1's forearm off its trunk in a
handshake; the collision limit's compact QP rows; the arm abduction itself."""

import mujoco
import numpy as np
import pytest
from _retarget_poses import arms_down, tpose

from marrs.skeleton import JOINT_INDEX, Skeleton
from marrs.synth.actions import BY_NAME
from marrs.synth.generate import generate
from marrs.synth.hands import finger_rotations, shape_vector
from marrs.synth.stage import Subject
from retarget.collision import CompactCollisionLimit
from retarget.retargeter import RetargetConfig, Retargeter
from retarget.robots import load_robot
from retarget.scaling import scale_human
from sim.scene import build_scene
from sim.simulate import simulate


@pytest.fixture(scope="module")
def robots():
    return {name: load_robot(name) for name in ("g1", "t1")}


def _contacts(robot, qpos):
    """Robot-robot contacts (geom names) at each configuration, kinematically."""
    m = robot.model
    d = mujoco.MjData(m)
    out = []
    for q in qpos:
        d.qpos[:] = q
        mujoco.mj_forward(m, d)
        out.append([(m.geom(c.geom1).name, m.geom(c.geom2).name) for c in d.contact[:d.ncon]])
    return out


def test_g1_hands_stay_off_its_hips_with_the_arms_hanging(robots):
    """The G1's hips stand out past its hanging hands: without the abduction the hands
    rested on the hip roll links in every tick of the pinned simulation."""
    robot = robots["g1"]
    clip = np.repeat(arms_down()[None], 20, 0)
    for offline in (False, True):
        traj = Retargeter(robot).run(clip, offline=offline)
        assert not any(_contacts(robot, traj.qpos(robot)))
        res = simulate(build_scene(robot, actor=False), traj)
        assert res.metrics.self_collision_ticks == 0, res.metrics.self_collision_pairs


def test_g1_fist_closes_round_the_thumb_without_passing_through_it(robots):
    """The thumb used to fold 2.4 cm into the curled middle finger."""
    robot = robots["g1"]
    pose = tpose()
    for side in ("left", "right"):
        for row, aa in finger_rotations(shape_vector("fist")[None], side).items():
            pose[row] = aa[0]
    traj = Retargeter(robot, RetargetConfig(filter=None)).run(np.repeat(pose[None], 3, 0))
    hand = [c for c in _contacts(robot, traj.qpos(robot))[-1] if "hand" in c[0] or "hand" in c[1]]
    assert hand == []


def test_t1_handshake_keeps_the_forearm_off_the_trunk(robots):
    """A synthetic handshake reaction (the test split's A058 touched Trunk with the right
    forearm in 221 of 484 ticks before collision avoidance was on for the T1)."""
    robot = robots["t1"]
    rng = np.random.default_rng(5)
    actor, reactor = Subject.sample(1, rng), Subject.sample(2, rng)
    s = generate(BY_NAME["handshake"], actor, reactor, rng)
    rt = Retargeter(robot, skeleton=reactor.skeleton())
    assert rt.ik.collision_limit is not None  # the T1's default
    traj = rt.run(s.reactor, offline=True)
    res = simulate(build_scene(robot, actor=False), traj)
    arm = [p for p in res.metrics.self_collision_pairs if "hand" in p or "AR" in p or "AL" in p]
    assert arm == []


def test_arm_abduction_turns_a_hanging_arm_out_and_leaves_a_raised_one(robots):
    robot = robots["g1"]
    assert robot.body_map.arm_abduction > 0
    s = scale_human(robot, Skeleton.default())
    plain = s.__class__(**{**s.__dict__, "arm_abduction": 0.0})
    wrist = JOINT_INDEX["left_wrist"], JOINT_INDEX["right_wrist"]
    down = arms_down()
    a, b = s.fk(down)[0], plain.fk(down)[0]
    for w, sign in zip(wrist, (1, -1), strict=True):  # human x: left
        assert sign * (a[w, 0] - b[w, 0]) > 0.03  # out, away from the body
    t = tpose()
    np.testing.assert_allclose(s.fk(t)[0], plain.fk(t)[0], atol=1e-12)  # horizontal: none
    up = tpose()
    up[JOINT_INDEX["left_shoulder"]] = (0, 0, 1.2)  # raised above the horizontal
    np.testing.assert_allclose(s.fk(up)[0], plain.fk(up)[0], atol=1e-12)
    # batched frames turn each frame by its own arm
    both = np.stack([down, t])
    np.testing.assert_allclose(s.fk(both)[0][0], a, atol=1e-12)


def test_compact_collision_limit_gives_minks_active_rows(robots):
    """The same constraint as mink's CollisionAvoidanceLimit, without its rows for pairs
    out of range (all-zero, infinite bound)."""
    import mink

    robot = robots["g1"]
    rt = Retargeter(robot, RetargetConfig(filter=None))
    rt.run(np.repeat(arms_down()[None], 3, 0))
    cfg = rt.ik.configuration
    lim = rt.ik.collision_limit
    assert isinstance(lim, CompactCollisionLimit)
    ref = mink.CollisionAvoidanceLimit(
        robot.model, geom_pairs=[(list(a), list(b)) for a, b in robot.body_map.collision_pairs],
        gain=lim.gain, minimum_distance_from_collisions=lim.minimum_distance_from_collisions,
        collision_detection_distance=lim.collision_detection_distance)
    assert len(lim.geom_id_pairs) == len(ref.geom_id_pairs) > 100
    for dist in (0.05, 0.2):  # with rows (0.2 m brings some pairs in range) and without
        lim.collision_detection_distance = ref.collision_detection_distance = dist
        a, b = lim.compute_qp_inequalities(cfg, 1 / 30), ref.compute_qp_inequalities(cfg, 1 / 30)
        active = np.isfinite(b.h)
        if not active.any():
            assert a.inactive
            continue
        order = lambda G, h: np.lexsort(np.column_stack([G, h]).T)  # noqa: E731
        ia, ib = order(a.G, a.h), order(b.G[active], b.h[active])
        np.testing.assert_allclose(a.G[ia], b.G[active][ib], atol=1e-12)
        np.testing.assert_allclose(a.h[ia], b.h[active][ib], atol=1e-12)
