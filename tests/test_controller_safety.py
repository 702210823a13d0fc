"""Safety filter, watchdog and interpolation: the guarantees the loop relies on."""

from __future__ import annotations

import numpy as np

from controller.interpolation import Interpolator
from controller.safety import SafetyConfig, SafetyFilter
from controller.watchdog import Watchdog, WatchdogConfig

DT = 1 / 30
LIMITS = np.array([[-1.0, 1.0], [-0.5, 2.0], [-2.0, 0.1]])


def test_nan_is_refused_and_the_last_safe_command_held():
    f = SafetyFilter(LIMITS, DT)
    q0 = f.reset(np.zeros(3))
    q = f(np.array([np.nan, 0.0, 0.0]))
    assert np.isfinite(q).all() and np.allclose(q, q0) and f.counts["nonfinite"] == 1


def test_limits_velocity_and_acceleration_hold_for_any_targets():
    c = SafetyConfig(max_velocity=3.0, max_acceleration=30.0, limit_margin=0.02)
    f = SafetyFilter(LIMITS, DT, c)
    rng = np.random.default_rng(0)
    q = f.reset(np.zeros(3))
    v = np.zeros(3)
    for _ in range(2000):
        t = rng.normal(size=3) * 5
        if rng.random() < 0.05:
            t[rng.integers(3)] = np.inf
        q2 = f(t)
        v2 = (q2 - q) / DT
        assert (q2 >= LIMITS[:, 0] + 0.02 - 1e-9).all() and (q2 <= LIMITS[:, 1] - 0.02 + 1e-9).all()
        assert (np.abs(v2) <= c.max_velocity + 1e-9).all()
        assert (np.abs(v2 - v) <= c.max_acceleration * DT + 1e-6).all()
        q, v = q2, v2


def test_reaches_a_target_without_overshoot():
    f = SafetyFilter(LIMITS, DT)
    q = f.reset(np.zeros(3))
    target = np.array([0.8, 1.5, -1.5])
    for _ in range(90):
        q = f(target)
        assert (np.abs(q) <= np.abs(target) + 0.01).all()  # [rad]
    assert np.allclose(q, target, atol=1e-6)


def test_watchdog_holds_blends_to_rest_and_resumes_smoothly():
    rest, live = np.zeros(2), np.array([1.0, -1.0])
    w = Watchdog(rest, WatchdogConfig(timeout=0.2, blend=1.0, resume=0.5))
    t = 0.0
    w.frame_arrived(t)
    for _ in range(30):  # stream; resume from rest finishes
        t += DT
        w.frame_arrived(t)
        out = w(t, live)
    assert w.state == "streaming" and np.allclose(out, live)
    stall = t
    outs = []
    held = []
    while t < stall + 1.8:  # silence
        t += DT
        o = w(t, None)
        if t - stall <= 0.2:
            assert o is None  # not yet silent: nothing new
        elif t - stall <= 0.2 + 0.3 - 1e-9:
            held.append(o)
            assert w.state == "hold"
        else:
            outs.append(o)
    assert len(held) >= 8 and np.allclose(held, live)  # the documented hold: 0.3 s at the last pose
    assert w.state == "rest"
    assert np.allclose(outs[0], live, atol=0.01)  # the blend starts from the held pose
    assert np.allclose(outs[-1], rest)  # at rest within 1 s after the 200 ms timeout and 0.3 s hold
    steps = np.abs(np.diff(outs, axis=0)).max()
    assert steps < 0.1  # a blend, not a jump
    w.frame_arrived(t)
    first = w(t, live)
    assert np.allclose(first, rest, atol=1e-6)  # resume starts where the robot is
    for _ in range(20):
        t += DT
        w.frame_arrived(t)
        o = w(t, live)
    assert w.state == "streaming" and np.allclose(o, live)
    assert [s for _, s in w.events] == ["streaming", "hold", "rest", "resume", "streaming"][1:] or \
        [s for _, s in w.events][-4:] == ["hold", "rest", "resume", "streaming"]


def test_interpolator_ramps_between_commands_and_never_extrapolates():
    it = Interpolator(np.zeros(1), period=DT)
    it.push(0.0, np.ones(1))
    assert np.allclose(it.sample(DT / 2), 0.5) and np.allclose(it.sample(5.0), 1.0)
    it.push(DT, np.array([3.0]))
    xs = [it.sample(DT + k * DT / 8)[0] for k in range(12)]
    assert min(xs) >= 1.0 - 1e-9 and max(xs) <= 3.0 + 1e-9 and np.all(np.diff(xs) >= -1e-12)


def test_a_late_command_ramps_over_the_gap_it_came_after():
    it = Interpolator(np.zeros(1), period=DT, max_ramp=3 * DT)
    it.push(0.0, np.ones(1))
    it.push(3 * DT, np.array([2.0]))  # three periods late: ramps over three
    assert np.allclose(it.sample(3 * DT + 1.5 * DT), 1.5) and np.allclose(it.sample(6 * DT), 2.0)
    it.push(13 * DT, np.array([3.0]))  # ten late: at most max_ramp
    assert np.allclose(it.sample(16 * DT), 3.0) and np.allclose(it.sample(14.5 * DT), 2.5)
    plain = Interpolator(np.zeros(1), period=DT)  # without max_ramp: one period, as before
    plain.push(0.0, np.ones(1))
    plain.push(3 * DT, np.array([2.0]))
    assert np.allclose(plain.sample(4 * DT), 2.0)
