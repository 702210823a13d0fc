"""Camera landmarks -> SMPL-X: landmarks made from project clips by forward kinematics in
MediaPipe's topology (noise, dropouts) are fitted back; errors in joint positions."""

import warnings

import numpy as np
import pytest

from marrs.data.regennet import list_keys, read_clip
from marrs.errors import MocapError
from marrs.filtering import OneEuroConfig, OneEuroFilter
from marrs.kinematics import forward_kinematics
from marrs.mocap.clip import StreamResampler
from marrs.mocap.fit import FitConfig, LandmarkFit
from marrs.mocap.hand_fit import FLEX_LIMITS, FOUR, SPREAD_LIMIT, HandFit, HandFitConfig
from marrs.mocap.landmarks import BODY, HAND_FINGERS, hand_landmarks, synthetic_landmarks
from marrs.rotations import axis_angle_to_matrix, geodesic_angle, matrix_to_axis_angle
from marrs.skeleton import BODY_JOINTS, HAND_JOINTS, JOINT_INDEX, LEFT_HAND, RIGHT_HAND, Skeleton

DEMO = "controller/data/demo_actor.h5"


def clips():
    c = read_clip(DEMO, list_keys(DEMO)[0])
    return [c.actor.astype(float), c.reactor.astype(float)]


def run_fit(pose, skeleton, config=None, **noise):
    body, vis, hands = synthetic_landmarks(pose, skeleton, rng=np.random.default_rng(1), **noise)
    fit = LandmarkFit(config)
    out = [fit.fit(t / 30, body[t], vis[t], (hands[t, 0], hands[t, 1])) for t in range(len(pose))]
    return fit, out


def errors(out, pose, skeleton):
    keep = [i for i, o in enumerate(out) if o is not None]
    got, ref = np.array([out[i] for i in keep]), pose[keep]
    a = forward_kinematics(got, skeleton).positions
    b = forward_kinematics(ref, skeleton).positions
    a, b = a - a[:, :1], b - b[:, :1]  # the camera gives no depth: compare about the pelvis
    e = np.linalg.norm(a - b, axis=-1)
    rot = geodesic_angle(axis_angle_to_matrix(got[:, :55]), axis_angle_to_matrix(ref[:, :55]))
    body = [j for j in BODY_JOINTS if j < 22]
    rel = []
    for side, hand in (("left", LEFT_HAND), ("right", RIGHT_HAND)):
        w = JOINT_INDEX[f"{side}_wrist"]
        rel.append(np.linalg.norm((a[:, list(hand)] - a[:, [w]]) - (b[:, list(hand)] - b[:, [w]]), axis=-1))
    return {"body_cm": 100 * e[:, body].mean(), "fingers_cm": 100 * e[:, list(HAND_JOINTS)].mean(),
            "fingers_wrist_cm": 100 * np.concatenate(rel, 1).mean(),
            "body_deg": np.degrees(rot[:, body].mean()), "kept": len(keep)}


# no filters, nor the hand fit's other look back (last frame's fingers in the palm's fit)
UNFILTERED = FitConfig(filter=None, hand_points_filter=None, height=1.70,
                       hands=HandFitConfig(rotation=None, shape=None, scale_s=0.0, finger_weight=0.0))


def test_exact_landmarks_fit_to_a_few_millimetres():
    sk = Skeleton.default()
    for pose in clips():
        _, out = run_fit(pose, sk, UNFILTERED)
        e = errors(out, pose, sk)
        assert e["kept"] == len(pose)
        assert e["body_cm"] < 0.6 and e["fingers_cm"] < 0.5, e
        assert e["fingers_wrist_cm"] < 0.05, e  # the fingers' model is the skeleton's: exact


def _hand_points(pose, sk, turn, scale):
    """Both hands' landmarks about their wrists, turned by `turn` and scaled (image units)."""
    fk = forward_kinematics(pose[None], sk)
    pts = np.stack([hand_landmarks(fk.positions, fk.rotations, sk, s)[0] for s in ("left", "right")])
    pts = (pts - pts[:, :1]) @ turn.T * scale
    wrists = fk.rotations[0, [JOINT_INDEX["left_wrist"], JOINT_INDEX["right_wrist"]]]
    return pts, turn @ wrists


def test_the_hand_fit_recovers_wrist_and_fingers_at_any_turn_and_image_scale():
    sk = Skeleton.default()
    pose = clips()[0]
    rng = np.random.default_rng(3)
    hf = HandFit(sk, HandFitConfig(rotation=None, shape=None, scale_s=0.0, spread_prior=0.0, finger_weight=0.0))
    rows = [[JOINT_INDEX[f"{s}_{f}{n}"] for f in FOUR for n in (1, 2, 3)] for s in ("left", "right")]
    four = [list(HAND_FINGERS).index(f) for f in FOUR]
    for t in (0, 40, 80, 116):
        turn = axis_angle_to_matrix(rng.normal(0.0, 1.0, 3))
        pts, wrist = _hand_points(pose[t], sk, turn, scale=rng.uniform(0.2, 3.0))
        rot, fingers, _ = hf.fit(pts, np.array([True, True]), 1 / 30)
        assert np.degrees(geodesic_angle(rot, wrist)).max() < 0.01
        # the four fingers' rotations (the thumb's twist is not in its points: the exact
        # test above holds its positions)
        want = axis_angle_to_matrix(pose[t][rows])  # (2, 12, 3, 3)
        assert np.degrees(geodesic_angle(fingers[:, four].reshape(2, 12, 3, 3), want)).max() < 0.05


def test_the_fingers_stay_within_their_limits_on_any_landmarks():
    """Landmarks in any disorder (noise the size of the hand, a hand bent backwards):
    spread and flexions never leave the anatomical ranges, rotations stay finite."""
    sk = Skeleton.default()
    hf = HandFit(sk, HandFitConfig(rotation=None, shape=None))
    pose = clips()[0]
    pts, _ = _hand_points(pose[0], sk, np.eye(3), 1.0)
    rng = np.random.default_rng(4)
    for k in range(50):
        noisy = pts + rng.normal(0.0, 0.05, pts.shape)
        if k % 2:
            noisy[:, :, 1] *= -1.0  # fingers curled the wrong way
        _, fingers, _ = hf.fit(noisy, np.array([True, True]), 1 / 30)
        assert np.isfinite(fingers).all()
        aa = matrix_to_axis_angle(fingers[:, [list(HAND_FINGERS).index(f) for f in FOUR]])  # (2, 4, 3, 3)
        hinge = np.where(np.arange(2)[:, None] == 0, -1.0, 1.0)  # flexion about -z (left), +z (right)
        flex = aa[..., 2] * hinge[..., None]
        assert (flex[..., 1:] >= FLEX_LIMITS[1:, 0] - 1e-9).all() and (flex[..., 1:] <= FLEX_LIMITS[1:, 1] + 1e-9).all()
        assert (np.abs(aa[..., 1:, :2]) < 1e-9).all()  # PIP and DIP: hinges only
        # the MCP: a spread about y then a flexion; its angle stays within both limits
        assert (np.linalg.norm(aa[..., 0, :], axis=-1) <= np.hypot(SPREAD_LIMIT, FLEX_LIMITS[0]).max() + 1e-6).all()


def _reference_finger(hf, side, finger, t, iterations):
    """One finger straightforwardly: its plane's in-palm direction the 2 x 2 scatter's
    major eigenvector (np.linalg.eigh, with the rest direction's pull), turned towards
    the rest direction; the spread the angle from it about y; the flexions a bone-by-bone
    start and Gauss-Newton steps on a numerical Jacobian of the chain's joint ends."""
    d0, length, prior = hf.d0[side, finger], hf.length[side, finger], hf._prior[side, finger]
    xz = t[:, ::2]
    _, vec = np.linalg.eigh(xz.T @ xz + prior)
    e = np.array([vec[0, 1], 0.0, vec[1, 1]])
    e = e if e @ d0 >= 0 else -e
    psi = np.clip(np.arctan2(d0[2] * e[0] - d0[0] * e[2], d0[0] * e[0] + d0[2] * e[2]), -SPREAD_LIMIT, SPREAD_LIMIT)
    c, s = np.cos(psi), np.sin(psi)
    e1 = np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]]) @ d0
    target = np.stack([t @ e1, -t[:, 1]], 1)  # (3, 2): along e1, palmar
    lo, hi = FLEX_LIMITS[:, 0], FLEX_LIMITS[:, 1]

    def ends(theta):
        out, p, phi = [], np.zeros(2), 0.0
        for bone, th in zip(length, theta, strict=True):
            phi += th
            p = p + bone * np.array([np.cos(phi), np.sin(phi)])
            out.append(p)
        return np.array(out)

    prev, heading, theta = np.zeros(2), 0.0, []
    for k in range(3):
        d = target[k] - prev
        theta.append(np.arctan2(d[1], d[0]) - heading)
        heading, prev = np.arctan2(d[1], d[0]), target[k]
    theta = np.clip(theta, lo, hi)
    h = 1e-6
    for _ in range(iterations):
        jac = np.stack([(ends(theta + h * e_j) - ends(theta - h * e_j)).ravel() / (2 * h) for e_j in np.eye(3)], 1)
        r = (ends(theta) - target).ravel()
        theta = np.clip(theta - np.linalg.solve(jac.T @ jac + 1e-6 * np.eye(3), jac.T @ r), lo, hi)
    return psi, theta


@pytest.mark.parametrize("iterations", [1, 3])
def test_the_finger_fit_equals_a_straightforward_reference(iterations):
    """The four fingers' spread and flexions, vectorised over both hands (complex planar
    chains, the plane's angle in closed form), against one finger at a time."""
    sk = Skeleton.default()
    hf = HandFit(sk, HandFitConfig(rotation=None, shape=None, iterations=iterations))
    pose = clips()[1]
    rng = np.random.default_rng(6)
    four = [list(HAND_FINGERS).index(f) for f in FOUR]
    for t in (10, 60, 100):
        pts, wrist = _hand_points(pose[t], sk, np.eye(3), 1.0)
        q = np.einsum("sji,snj->sni", wrist, pts) + rng.normal(0.0, 0.01, pts.shape)  # in the wrist's frame
        out = hf._fingers(q)
        for side in range(2):
            for i, f in enumerate(FOUR):
                idx = HAND_FINGERS[f]
                psi, theta = _reference_finger(hf, side, i, q[side, list(idx[1:])] - hf.mcp[side, i], iterations)
                mcp, pip, dip = out[side, four[i]]
                sign = hf.hinge_sign[side, i]
                assert np.arctan2(mcp[0, 2], mcp[2, 2]) == pytest.approx(psi, abs=1e-6)
                got = [np.arctan2(m[1, 0], m[1, 1]) * sign for m in (mcp, pip, dip)]
                np.testing.assert_allclose(got, theta, atol=1e-6)


@pytest.mark.parametrize("noise", [0.010, 0.020])
def test_noisy_landmarks_with_dropouts_fit_within_the_targets(noise):
    """Landmarks +-1 and +-2 cm (every one, hands too), vanishing for 3-15 frames at random,
    on a 1.80 m subject whose height the fit estimates: body joints <= 3 cm mean, finger
    joints <= 2 cm mean, about their wrist and in the world, where the wrist's error adds
    (the fit's settings chosen on other clips: docs/inputs.md)."""
    sk = Skeleton.default(1.80)
    for pose in clips():
        fit, out = run_fit(pose, sk, noise=noise, dropout=0.0005)
        e = errors(out, pose, sk)
        assert fit.height == pytest.approx(1.80, abs=0.05)
        assert e["body_cm"] <= 3.0, e
        assert e["fingers_wrist_cm"] <= 2.0, e
        assert e["fingers_cm"] <= (1.2 if noise <= 0.01 else 2.0), e
        assert e["kept"] >= 0.9 * len(pose)


def test_an_occluded_arm_holds_then_relaxes_to_rest():
    pose = clips()[0]
    body, vis, hands = synthetic_landmarks(pose)
    fit = LandmarkFit(FitConfig(hold_s=0.3, relax_s=0.6))
    el = JOINT_INDEX["left_elbow"]
    outs = []
    for t in range(len(pose)):
        v = vis[t].copy()
        if t >= 30:
            v[[BODY["left_elbow"], BODY["left_wrist"]]] = 0.1  # the arm leaves the view
        outs.append(fit.fit(t / 30, body[t], v, (None, hands[t, 1])))
    held = outs[29][el]
    np.testing.assert_allclose(outs[36][el], held)  # 0.23 s later: held
    assert np.linalg.norm(outs[48][el]) < np.linalg.norm(held)  # relaxing
    assert np.linalg.norm(outs[60][el]) < 1e-9  # 1 s later: at rest
    assert np.linalg.norm(outs[60][JOINT_INDEX["right_elbow"]]) > 0  # the other arm still moves


def test_a_lost_person_gives_no_pose_and_starts_afresh():
    pose = clips()[0][:20]
    body, vis, hands = synthetic_landmarks(pose)
    fit = LandmarkFit()
    assert fit.fit(0.0, body[0], vis[0]) is not None
    assert fit.fit(1 / 30, None) is None  # nobody in the picture
    v = vis[2].copy()
    v[BODY["left_shoulder"]] = 0.0
    assert fit.fit(2 / 30, body[2], v) is None  # a shoulder hidden: no guess either
    assert fit.fit(3 / 30, body[3], vis[3]) is not None
    with pytest.raises(MocapError, match="not after"):
        fit.fit(3 / 30, body[4], vis[4])
    with pytest.raises(MocapError, match=r"\(33, 3\)"):
        fit.fit(5 / 30, body[4][:20], vis[4])


def test_the_stream_resampler_makes_30_fps_from_any_rate():
    r = StreamResampler(30.0)
    out = []
    t = 0.0
    rng = np.random.default_rng(0)
    for _ in range(240):  # 4 s at ~60 Hz with jitter
        t += 1 / 60 + rng.uniform(-0.003, 0.003)
        pose = np.zeros((56, 3))
        pose[55] = [t, 0.0, 0.0]  # the root moves 1 m/s: the frame's x is its time
        out += r.push(t, pose)
    ks = [k for k, _, _ in out]
    assert ks == list(range(len(ks)))
    times = np.array([tk for _, tk, _ in out])
    np.testing.assert_allclose(np.diff(times), 1 / 30, atol=1e-9)
    # interpolated (a sample within 1 % of a period of a grid time is taken as it is)
    np.testing.assert_allclose([p[55, 0] for _, _, p in out], times, atol=0.01 / 30 + 1e-9)
    gap = r.push(t + 2.0, np.zeros((56, 3)))  # a 2 s silence: k jumps with the time
    assert gap[0][0] >= ks[-1] + 59


def test_one_euro_takes_the_sample_step():
    f = OneEuroFilter(1 / 30, OneEuroConfig(min_cutoff=1.0, beta=0.0))
    g = OneEuroFilter(1 / 30, OneEuroConfig(min_cutoff=1.0, beta=0.0))
    f(np.zeros(3))
    g(np.zeros(3))
    a = f(np.ones(3), dt=1 / 30)
    b = g(np.ones(3), dt=1 / 10)  # a longer step lets more of the change through
    assert 0 < a[0] < b[0] < 1
    with pytest.raises(ValueError, match="dt must be > 0"):
        f(np.ones(3), dt=0.0)


def test_one_euro_restart_starts_rows_afresh():
    """Two signals in one filter: a row restarted passes its next sample through as a
    first one does; the other keeps its smoothing."""
    f = OneEuroFilter(1 / 30, OneEuroConfig(min_cutoff=1.0, beta=0.0))
    f(np.zeros((2, 3)))
    f.restart(np.full((2, 3), 5.0), np.array([True, False]))
    y = f(np.full((2, 3), 5.0))
    np.testing.assert_allclose(y[0], 5.0)
    assert 0 < y[1, 0] < 5.0


def test_degenerate_hand_landmarks_give_finite_poses():
    """A hand's landmarks all at one point, at a huge or a vanishing scale, or with a NaN
    (dropped: the hand counts as unseen), with the other hand coming and going: every
    pose finite, and no numpy warning (division by zero, an SVD of nothing)."""
    pose = clips()[0][:40]
    body, vis, hands = synthetic_landmarks(pose, rng=np.random.default_rng(0), noise=0.01)
    bad = {5: np.zeros((21, 3)), 6: np.full((21, 3), 0.5), 7: hands[7, 0] * 1e6, 8: hands[8, 0] * 1e-9,
           9: np.where(np.arange(21)[:, None] == 3, np.nan, hands[9, 0])}
    fit = LandmarkFit()
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        for t in range(len(pose)):
            out = fit.fit(t / 30, body[t], vis[t], (bad.get(t, hands[t, 0]), hands[t, 1] if t % 7 else None))
            assert out is not None and np.isfinite(out).all(), t
