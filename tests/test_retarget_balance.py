"""Balanced whole-body IK (retarget/balance.py): planted feet, the CoM over the support,
feet lifting only with the person's and only over the other foot, the stand mode, the
free-root physics it is for, and a robot without feet."""


import mujoco
import numpy as np
import pytest
from _retarget_poses import arms_down, motion, reach, robot_without_feet

from marrs.skeleton import JOINT_INDEX
from retarget.balance import ComPolygonLimit, find_feet, hull, margin, resolve_legs
from retarget.errors import RetargetError
from retarget.ik import IKConfig
from retarget.retargeter import RetargetConfig, Retargeter
from retarget.robots import load_robot
from sim.scene import build_scene
from sim.simulate import SimConfig, simulate

LEGGED = ("op3", "g1", "h1", "t1", "humanoid")


@pytest.fixture(scope="module")
def robots():
    return {name: load_robot(name) for name in LEGGED}


def stream(rt, clip):
    """Step through `clip`; per frame the IK's configuration (nq,) and the balancer."""
    rt.reset()
    qs = []
    for x in clip:
        rt.step(x)
        qs.append(rt.ik.configuration.q.copy())
    return np.array(qs)


def feet_and_com(robot, bal, qpos):
    m = robot.model
    d = mujoco.MjData(m)
    feet, rots, com = [], [], []
    for q in qpos:
        d.qpos[:] = q
        mujoco.mj_kinematics(m, d)
        mujoco.mj_comPos(m, d)
        feet.append([d.xpos[f.body_id].copy() for f in bal.feet])
        rots.append([d.xmat[f.body_id].reshape(3, 3).copy() for f in bal.feet])
        com.append(d.subtree_com[bal.root_body, :2].copy())
    return np.array(feet), np.array(rots), np.array(com)


def lift_left_leg(frames=75):
    """Arms down and a reach; the left leg lifted (hip and knee flexed) in the middle."""
    out = []
    for t in range(frames):
        p = reach(min(1.0, t / 30)) if t else arms_down()
        a = np.clip(min(t - 20, 60 - t) / 8, 0, 1)  # up from frame 20, down by frame 60
        p[JOINT_INDEX["left_hip"]] = (-0.7 * a, 0, 0)
        p[JOINT_INDEX["left_knee"]] = (1.2 * a, 0, 0)
        out.append(p)
    return np.array(out)


def test_hull_and_margin():
    square = hull(np.array([[0, 0], [1, 0], [1, 1], [0, 1], [0.5, 0.5]]))
    assert len(square) == 4
    assert margin(np.array([0.5, 0.5]), square) == pytest.approx(0.5)
    assert margin(np.array([0.9, 0.5]), square) == pytest.approx(0.1)
    assert margin(np.array([1.2, 0.5]), square) == pytest.approx(-0.2)


@pytest.mark.parametrize("name", LEGGED)
def test_feet_are_found_with_their_soles(name, robots):
    feet = find_feet(robots[name])
    assert len(feet) == 2
    for f in feet:
        assert f.height > 0 and f.half_width > 0.005 and len(f.sole) >= 3
        assert f.frames  # a body-map frame on the foot follows the person's


@pytest.mark.parametrize("name", LEGGED)
@pytest.mark.parametrize("legs", ("follow", "stand"))
def test_stance_feet_stay_planted_flat_and_the_com_inside(name, legs, robots):
    robot = robots[name]
    rt = Retargeter(robot, RetargetConfig(ik=IKConfig(legs=legs), filter=None))
    bal = rt.ik.balancer
    qpos = stream(rt, motion(40))
    feet, rots, com = feet_and_com(robot, bal, qpos)
    # No foot lifted in this motion (the person's feet stay down): not a millimetre of
    # slide, soles on the floor, flat (the foot's standing roll and pitch).
    assert bal.lifts == 0
    assert np.abs(feet - feet[0]).max() < 1e-3
    for i, f in enumerate(bal.feet):
        assert np.abs(feet[:, i, 2] - f.height).max() < 1e-3
        up = rots[:, i] @ f.rest_rot.T
        assert np.all(up[:, 2, 2] > np.cos(np.radians(1.0)))
    poly = bal.support()
    margins = np.array([margin(c, poly) for c in com])
    assert margins.min() >= bal.margin - 2e-3


@pytest.mark.parametrize("name", ("op3", "g1"))
def test_stand_holds_the_legs_and_root_while_the_arms_follow(name, robots):
    robot = robots[name]
    rt = Retargeter(robot, RetargetConfig(ik=IKConfig(legs="stand"), filter=None))
    bal = rt.ik.balancer
    qpos = stream(rt, lift_left_leg(50))
    assert np.abs(qpos[1:, bal.leg_qpos] - qpos[1, bal.leg_qpos]).max() < 1e-9
    assert np.abs(qpos[1:, :7] - qpos[1, :7]).max() < 1e-9
    arms = [robot.qpos_index[i] for i, j in enumerate(robot.joint_names)
            if "sho" in j.lower() or "elbow" in j.lower()]
    assert np.ptp(qpos[:, arms], axis=0).max() > 0.3  # the reach
    assert bal.lifts == 0  # stand never lifts a foot


@pytest.mark.parametrize("name", ("op3", "g1", "humanoid"))
def test_a_foot_lifts_only_with_the_persons_and_over_the_other_foot(name, robots):
    robot = robots[name]
    rt = Retargeter(robot, RetargetConfig(ik=IKConfig(legs="follow"), filter=None))
    bal = rt.ik.balancer
    clip = lift_left_leg(95)
    qpos = stream(rt, clip)
    feet, _, com = feet_and_com(robot, bal, qpos)
    left = next(i for i, f in enumerate(bal.feet) if f.body.lower().startswith("l"))
    right = 1 - left
    up = feet[:, left, 2] - bal.feet[left].height > 0.005
    assert up.any() and bal.lifts == 1  # it did lift, once
    assert not up[:21].any()  # not before the person's foot left the floor (frame 20)
    # the stance foot stays (within 3 mm at the landing, where the pelvis catches up)
    assert np.abs(feet[:, right] - feet[0, right]).max() < 3e-3
    right_sole = hull(bal.sole_world(right, *bal.plant[right]))
    assert all(margin(c, right_sole) > 0 for c in com[up])  # CoM over the stance foot
    assert not up[-5:].any()  # and it is down again after the person's


def test_balanced_free_physics_stands_and_does_not_slide(robots):
    robot = robots["op3"]
    clip = motion(45)
    scene = build_scene(robot, actor=False)
    for legs in ("follow", "stand"):
        traj = Retargeter(robot, RetargetConfig(ik=IKConfig(legs=legs))).run(clip)
        m = simulate(scene, traj, config=SimConfig(mode="free")).metrics
        assert not m.fell and m.fall_reason is None
        assert m.stance_slide < 0.005
        assert m.com_margin_min > 0.005


def test_a_foot_tipped_onto_its_edge_is_a_stumble_and_a_flat_stance_is_not(robots):
    # A stumble (sim/metrics.py) is a foot on the floor tilted past STUMBLE_TILT, reported
    # apart from a fall: the robot may stay up.
    from sim.metrics import STUMBLE_TILT
    robot = robots["op3"]
    scene = build_scene(robot, actor=False)
    traj = Retargeter(robot, RetargetConfig(ik=IKConfig(legs="stand"))).run(motion(45))
    flat = simulate(scene, traj, config=SimConfig(mode="free")).metrics
    assert not flat.stumbled and flat.stumble_reason is None and flat.foot_tilt_max < 2.0
    tipped = {}
    for roll in (0.3, 0.6):  # the left ankle rolled over 0.5 s: the sole lifts off one edge
        q = traj.q.copy()
        q[:, robot.joint_index("l_ank_roll")] += roll * np.clip(np.arange(len(q)) / 15, 0, 1)
        tipped[roll] = simulate(scene, traj._replace(q=q), config=SimConfig(mode="free")).metrics
    assert not tipped[0.3].stumbled and flat.foot_tilt_max < tipped[0.3].foot_tilt_max < STUMBLE_TILT
    m = tipped[0.6]
    assert m.stumbled and not m.fell and 0 < m.stumble_time < 1.0
    assert m.foot_tilt_max > STUMBLE_TILT
    assert m.stumble_reason.startswith("foot l_ank_roll_link on the floor tipped onto its edge")
    assert f"up to {m.foot_tilt_max:.0f} deg (a stumble: over 20)" in m.stumble_reason
    assert m.as_dict()["stumble_time"] == m.stumble_time


def test_offline_keeps_the_planted_legs(robots):
    robot = robots["g1"]
    rt = Retargeter(robot, RetargetConfig(ik=IKConfig(legs="follow")))
    raw = Retargeter(robot, RetargetConfig(ik=IKConfig(legs="follow"), filter=None))
    clip = motion(30)
    off, ik = rt.run(clip, offline=True), raw.run(clip)
    legs = [robot.joint_index(j) for j in rt.ik.balancer.leg_joints]
    np.testing.assert_allclose(off.q[:, legs], ik.q[:, legs])
    np.testing.assert_allclose(off.root_pos, ik.root_pos)


def test_a_robot_without_feet_is_pinned_only(tmp_path):
    robot = load_robot(robot_without_feet(tmp_path))
    for legs in ("follow", "stand"):
        with pytest.raises(RetargetError, match=r"no foot frames in .*nofeet\.body_map\.json; "
                                                r"pinned mode only"):
            resolve_legs(robot, legs)
        with pytest.raises(RetargetError, match="no foot frames"):
            Retargeter(robot, RetargetConfig(ik=IKConfig(legs=legs)))
    assert resolve_legs(robot, "robot") is None  # its default: unbalanced, pinned
    with pytest.raises(RetargetError, match="unknown legs mode 'walk'"):
        resolve_legs(load_robot("op3"), "walk")


def test_com_limit_pushes_the_com_back_inside():
    robot = load_robot("op3")
    lim = ComPolygonLimit(robot.model, robot.model.body(robot.body_map.root).id, gain=0.5)
    import mink
    cfg = mink.Configuration(robot.model)
    cfg.update(robot.model.qpos0.copy())
    c = cfg.data.subtree_com[lim.body, :2]
    lim.set_polygon(np.array([[1.0, 0.0]]), np.array([c[0] - 0.01]))  # 1 cm beyond x
    G, h = lim.compute_qp_inequalities(cfg, 0.01)
    assert G.shape == (1, robot.model.nv) and h[0] == pytest.approx(-0.005)


def _com_limit_at_rest(velocity):
    """The OP3 at its zero pose, a CoM limit on a square 5 cm around its CoM (ZMP 4 cm,
    capture point 3 cm), the CoM moving at `velocity` [m/s] over the last two frames."""
    import mink
    robot = load_robot("op3")
    m = robot.model
    lim = ComPolygonLimit(m, m.body(robot.body_map.root).id, gain=0.5)
    cfg = mink.Configuration(m)
    cfg.update(m.qpos0.copy())
    c = cfg.data.subtree_com[lim.body, :2].copy()
    n = np.array([[1.0, 0.0], [-1.0, 0.0], [0.0, 1.0], [0.0, -1.0]])
    b = n @ c + 0.05
    lim.set_polygon(n, b, b - 0.01, b - 0.02)
    lim.push(c - np.asarray(velocity) * lim.frame_dt)
    lim.push(c)
    jac = np.zeros((3, m.nv))
    mujoco.mj_jacSubtreeCom(m, cfg.data, jac, lim.body)

    def dq_for(dc):  # a displacement moving the CoM by dc [m]
        return np.linalg.lstsq(jac[:2], np.asarray(dc, dtype=float), rcond=None)[0]
    return lim, cfg, dq_for


def test_the_zmp_rows_bound_the_com_acceleration_both_ways():
    v = np.array([0.1, 0.0])  # 0.1 m/s towards +x, the capture point well inside
    lim, cfg, dq_for = _com_limit_at_rest(v)
    G, h = lim.compute_qp_inequalities(cfg, lim.frame_dt)
    assert G.shape == (8, cfg.model.nv)  # 4 ZMP rows, 4 capture-point rows: no position rows
    ok = lambda dq: bool(np.all(G @ dq <= h + 1e-9))  # noqa: E731
    assert ok(dq_for(v * lim.frame_dt))  # going on at the same speed
    assert ok(dq_for(0.9 * v * lim.frame_dt))  # braking a little
    assert not ok(dq_for(0 * v))  # a stop within one frame throws the ZMP 20 cm behind
    assert not ok(dq_for(3 * v * lim.frame_dt))  # nor may it speed up at 6 m/s^2
    lim.dynamic = False  # the fallback: the position rows alone
    G, h = lim.compute_qp_inequalities(cfg, lim.frame_dt)
    assert G.shape[0] == 4 and np.all(G @ dq_for(0 * v) <= h)


def test_the_capture_point_rows_brake_before_the_edge_and_never_let_it_further_out():
    probe, cfg, _ = _com_limit_at_rest([0.0, 0.0])
    z = cfg.data.subtree_com[probe.body, 2]
    t = 1 / np.sqrt(9.81 / z)  # the capture point is c + velocity * t
    dt = probe.frame_dt
    # 3.5 cm ahead: inside the ZMP's 4 cm, out of its own 3 cm: it has to come back
    lim, cfg, dq_for = _com_limit_at_rest([0.035 / t, 0.0])
    G, h = lim.compute_qp_inequalities(cfg, dt)
    v = 0.035 / t
    assert not np.all(G[4:] @ dq_for([v * dt, 0]) <= h[4:])  # on at the same speed
    assert np.all(G[4:] @ dq_for([0.5 * v * dt, 0]) <= h[4:] + 1e-9)  # braking
    # 8 cm ahead, past the ZMP's polygon too: it may not go further out
    lim, cfg, dq_for = _com_limit_at_rest([0.08 / t, 0.0])
    G, h = lim.compute_qp_inequalities(cfg, dt)
    v = 0.08 / t
    assert not np.all(G[4:] @ dq_for([v * dt * 1.05, 0]) <= h[4:])
    assert np.all(G[4:] @ dq_for([v * dt * 0.7, 0]) <= h[4:] + 1e-9)  # braking


def test_the_stances_polygon_and_rows_are_those_of_the_feet_planted_now(robots):
    """The balancer keeps a stance's polygon, its half-planes and the double-support rows
    while the feet stay (each frame the same); a foot planted elsewhere, even on the
    same spot, gets its own, computed anew."""
    from retarget.balance import Balancer, halfplanes

    bal = Balancer(robots["g1"], "follow")
    xy = [np.array([0.0, 0.1]), np.array([0.0, -0.1])]
    bal.plant = [(xy[0], 0.0), (xy[1], 0.0)]

    def fresh():
        return hull(np.concatenate([bal.sole_world(i, *bal.plant[i]) for i in (0, 1)]))
    bal._share = bal.config.share  # the double-support rows at their full share
    bal._set_support()
    poly, rows = bal.support(), bal.com_limit.N
    assert bal.support() is poly and np.array_equal(poly, fresh())
    bal._set_support()
    assert bal.com_limit.N is rows  # the same stance: nothing computed again
    for moved in (xy[0] + [0.05, 0.02], xy[0].copy()):
        bal.plant[0] = (moved, 0.1)
        bal._set_support()
        assert np.array_equal(bal.support(), fresh())
        n, b = halfplanes(bal.support())
        assert np.allclose(bal.com_limit.N[:len(n)], n)
        assert np.allclose(bal.com_limit.b[:len(b)], b - bal.margin)
        assert np.allclose(bal.com_task.target_com[:2], fresh().mean(axis=0))
        p0, p1 = (bal.sole_world(i, *bal.plant[i]).mean(axis=0) for i in (0, 1))
        u = (p1 - p0) / np.linalg.norm(p1 - p0)  # the rows across the line between the soles
        assert np.allclose(bal.com_limit.N[-2:], [-u, u])
        bal.plant[0] = (xy[0], 0.0)
        bal._set_support()
        assert np.array_equal(bal.support(), fresh())


def test_the_limits_excess_is_how_far_the_pose_as_it_stands_is_outside():
    lim, cfg, _ = _com_limit_at_rest([0.0, 0.0])
    assert lim.excess(cfg) == 0.0  # still, in the middle of its polygons
    lim, cfg, _ = _com_limit_at_rest([0.1, 0.0])
    # Stopped within a frame from 0.1 m/s: the ZMP lands (z / g) 3 m/s^2 behind the CoM,
    # past its polygon's edge 4 cm behind
    z = cfg.data.subtree_com[lim.body, 2]
    assert lim.excess(cfg) == pytest.approx(z / 9.81 * 0.1 / lim.frame_dt - 0.04, rel=0.05)
    lim.dynamic = False  # the position rows alone: they bring a CoM back over several QPs
    assert lim.excess(cfg) == 0.0


def swinging_arms(frames=90, period=8):
    """Arms down, then both arms swung between down and forward every `period` frames
    (3.75 Hz at 30 fps: a fast wave, faster than a person's)."""
    out = []
    for t in range(frames):
        s = 0.5 - 0.5 * np.cos(2 * np.pi * t / period) if t >= 10 else 0.0
        p = reach(s)
        p[JOINT_INDEX["left_shoulder"]] = (0, 1.4 * (1 - s), -1.45 * s)
        out.append(p)
    return np.array(out)


def test_fast_arms_do_not_carry_the_capture_point_out_frame_by_frame(robots, monkeypatch):
    """The ZMP and capture-point rows are linear in the step; a fast arm's step curves
    away from them, so the CoM lands off the row and its capture point nine times as far.
    A corrective QP puts the frame back inside (IKSolver.solve): without it the G1's
    capture point ends up centimetres outside its polygon on these swings."""
    import retarget.ik as ik

    def worst(tolerance):
        monkeypatch.setattr(ik, "COM_TOLERANCE", tolerance)
        rt = Retargeter(robots["g1"], RetargetConfig(ik=IKConfig(legs="follow")))
        bal, after = rt.ik.balancer, rt.ik.balancer.after_solve
        out = []
        bal.after_solve = lambda cfg: (out.append(bal.com_limit.excess(cfg)), after(cfg))
        stream(rt, swinging_arms())
        assert rt.ik.balance_fallbacks == rt.ik.dynamic_fallbacks == 0
        return max(out), rt.ik.corrections
    excess, corrections = worst(ik.COM_TOLERANCE)
    assert corrections > 10 and excess < 2.5 * ik.COM_TOLERANCE
    excess, corrections = worst(np.inf)  # no correction
    assert corrections == 0 and excess > 0.02


def test_in_double_support_both_feet_keep_a_share_of_the_load(robots):
    robot = robots["g1"]
    rt = Retargeter(robot, RetargetConfig(ik=IKConfig(legs="follow")))
    stream(rt, np.repeat(arms_down()[None], 40, axis=0))
    bal, lim = rt.ik.balancer, rt.ik.balancer.com_limit
    assert lim.extra == 2 and bal._share == pytest.approx(bal.config.share)
    p0, p1 = (bal.sole_world(i, *bal.plant[i]).mean(axis=0) for i in range(2))
    t = (lim.history[-1] - p0) @ (p1 - p0) / np.sum((p1 - p0) ** 2)
    assert bal.config.share - 1e-6 <= t <= 1 - bal.config.share + 1e-6


def test_the_limit_is_loosened_step_by_step_and_put_back():
    lim, cfg, _ = _com_limit_at_rest([0.1, 0.0])
    lim.set_polygon(lim.N, lim.b, lim.b_zmp, lim.b_dcm, extra=1)  # the last row: a "share" row
    rows = []
    gen = lim.relaxations((0.01, 0.03))
    for step in gen:
        G, h = lim.compute_qp_inequalities(cfg, lim.frame_dt)
        rows.append((step, G.shape[0], lim.slack))
        if step == "slack" and lim.slack == 0.03:
            gen.close()  # a QP met it: what it changed goes back
    assert rows == [("share", 6, 0.0), ("slack", 6, 0.01), ("slack", 6, 0.03)]
    assert (lim.use_extra, lim.slack, lim.dynamic) == (True, 0.0, True)
    assert list(lim.relaxations(())) == ["share", "position"]
    assert lim.compute_qp_inequalities(cfg, lim.frame_dt).G.shape[0] == 8


def test_the_balance_bench_reports_each_clip_against_the_unbalanced_ik(robots):
    from retarget.bench import pick_clips
    from sim.balance_bench import balance_figures
    clips = pick_clips(None)  # the built-in motion
    out = balance_figures(robots["op3"], clips, legs=("follow",))
    assert set(out) == {"clips", "frames", "pinned_ik", "follow"} and out["clips"] == 1
    f = out["follow"]
    assert f["falls"] == 0 and f["fallen"] == [] and len(f["per_clip"]) == 1
    assert f["stumbles"] == 0 and f["stumbled"] == [] and f["per_clip"][0]["stumble_time"] is None
    assert 0 <= f["foot_tilt_max_deg"]["median"] <= f["foot_tilt_max_deg"]["max"] < 5
    assert f["stance_slide_m"]["max"] < 0.01 and f["com_margin_m"]["min"] > 0
    assert f["dynamic_fallbacks"] == f["per_clip"][0]["dynamic_fallbacks"] >= 0
    assert f["com_fallbacks"] == 0 and f["upper_error_vs_pinned_ik"] > 0


@pytest.mark.parametrize("name", LEGGED)
def test_a_balancing_retargeter_filters_with_the_robots_balance_filter(name, robots):
    """While the IK balances the robot (follow, stand) the output filter is the body map's
    `balance_filter` where it names one (a lower cutoff: docs/retarget.md), in stand its
    `stand_filter` where it names one; unbalanced, or with a filter given, what was asked
    for."""
    from marrs.filtering import OneEuroConfig

    robot = robots[name]
    bm = robot.body_map
    balanced = bm.balance_filter or bm.filter
    assert Retargeter(robot, RetargetConfig(ik=IKConfig(legs="follow"))).filter_config == balanced
    stand = Retargeter(robot, RetargetConfig(ik=IKConfig(legs="stand"))).filter_config
    assert stand == (bm.stand_filter or balanced)
    assert Retargeter(robot, RetargetConfig(ik=IKConfig(legs=None))).filter_config == bm.filter
    mine = OneEuroConfig(min_cutoff=3.0, beta=0.0, order=2)
    assert Retargeter(robot, RetargetConfig(ik=IKConfig(legs="follow"), filter=mine)).filter_config == mine
    assert Retargeter(robot, RetargetConfig(ik=IKConfig(legs="follow"), filter=None)).filter_config is None
    if bm.balance_filter is not None:  # slower: more smoothing, more lag
        assert bm.balance_filter.min_cutoff < bm.filter.min_cutoff
    if bm.stand_filter is not None:  # slower still
        assert bm.stand_filter.min_cutoff < balanced.min_cutoff


@pytest.mark.parametrize("field, bad, message", [
    ("balance_filter", {"min_cutoff": 1.5, "cutoff": 2},
     r"balance_filter has unknown key\(s\) cutoff; valid: min_cutoff, beta"),
    ("balance_filter", {"min_cutoff": 0.0}, r"balance_filter\.min_cutoff 0\.0 must be a number of Hz > 0"),
    ("balance_filter", {"min_cutoff": float("nan")}, r"balance_filter\.min_cutoff nan"),
    ("balance_filter", {"order": 0}, r"balance_filter\.order 0 must be an integer >= 1"),
    ("balance_filter", {"beta": -1}, r"balance_filter\.beta -1 must be a number >= 0"),
    ("balance_filter", [1.5], r"balance_filter must be an object with min_cutoff"),
    ("stand_filter", {"min_cutoff": -1.0}, r"stand_filter\.min_cutoff -1\.0 must be a number of Hz > 0"),
    ("stand_filter", "slow", r"stand_filter must be an object with min_cutoff"),
])
def test_a_bad_balance_filter_is_refused_by_field(tmp_path, field, bad, message):
    import json
    import shutil

    folder = tmp_path / "g1"
    shutil.copytree(load_robot("g1").folder, folder)
    raw = json.loads((folder / "body_map.json").read_text())
    raw[field] = bad
    (folder / "body_map.json").write_text(json.dumps(raw))
    with pytest.raises(RetargetError, match=r"body_map\.json: " + message):
        load_robot("g1", folder=folder)
