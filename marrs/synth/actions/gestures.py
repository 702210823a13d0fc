"""Gestures answered in kind: wave, point (turn and look), bow, finger-guessing."""

from __future__ import annotations

import numpy as np

from marrs.synth.curves import pulse, ramp
from marrs.synth.hands import RPS
from marrs.synth.stage import Person, Stage, oscillate


def _wave(P: Person, side: str, t: np.ndarray, start: float, duration: float, freq: float,
          toward: np.ndarray) -> None:
    sg = 1.0 if side == "left" else -1.0
    w = pulse(t, start, P.s(0.7), duration, P.s(0.7))
    hand = P.world((sg * 0.32 * P.scale, 0.97 * P.subject.height, 0.12 * P.scale))
    lateral = P.world((1.0, 0.0, 0.0)) - P.origin
    path = hand + np.outer(oscillate(t, start + P.s(0.5), duration, freq, 0.09 * P.scale), lateral)
    P.reach(side, path, w, palm=toward - P.origin, pole=[sg * 1.0, -1.0, -0.2])
    P.hand(side, [(0, "relaxed"), (start + 0.2, "flat"), (start + duration + 0.4, "flat"),
                  (start + duration + 0.8, "relaxed")])


def wave(st: Stage, rng: np.random.Generator) -> tuple[str, float]:
    A, R, t = st.A, st.R, st.t
    t0 = rng.uniform(0.2, 0.9)
    dur = A.s(rng.uniform(1.0, 1.8))
    freq = rng.uniform(1.4, 2.2) * A.subject.tempo
    _wave(A, "right", t, t0, dur, freq, R.origin)
    A.look(R.world((0, 0.92 * R.subject.height, 0)), ramp(t, t0 - 0.3, 0.3))
    st.actor()
    mode = str(rng.choice(["right_hand", "left_hand"]))
    r0 = t0 + st.delay + 0.15
    # Waves back in the actor's rhythm, a little shorter.
    _wave(R, mode.split("_")[0], t, r0, dur * rng.uniform(0.75, 1.0), freq * rng.uniform(0.9, 1.1), A.origin)
    R.look(A.world((0, 0.92 * A.subject.height, 0)), ramp(t, r0 - 0.1, 0.3))
    return mode, r0 + dur + 0.9


def point(st: Stage, rng: np.random.Generator) -> tuple[str, float]:
    A, R, t = st.A, st.R, st.t
    t0 = rng.uniform(0.2, 0.9)
    # A spot off to one side of the reactor, 2-3 m from it, low or at eye level.
    side_sign = float(rng.choice([-1.0, 1.0]))
    angle = rng.uniform(0.6, 1.3)
    rng_d = rng.uniform(2.0, 3.0)
    back = -(R.origin - A.origin) / st.distance  # the reactor's forward (toward the actor)
    fwd_r = -back
    left_r = np.cross([0.0, 1.0, 0.0], -fwd_r)
    # Rotate the reactor's forward by +-angle about the vertical.
    direction = np.cos(angle) * -fwd_r + np.sin(angle) * left_r * side_sign
    spot = R.origin + direction * rng_d + [0.0, rng.uniform(0.2, 1.4), 0.0]
    raise_t = A.s(rng.uniform(0.45, 0.7))
    hold = A.s(rng.uniform(0.9, 1.5))
    w = pulse(t, t0, raise_t, hold, A.s(0.6))
    sh = A.world((-0.18 * A.scale, 0.82 * A.subject.height, 0.0))
    aim = sh + (spot - sh) / np.linalg.norm(spot - sh) * 0.6 * A.subject.height / 1.7 * 1.0
    A.reach("right", aim, w, palm=[0.0, -1.0, 0.0])
    A.hand("right", [(0, "relaxed"), (t0 + 0.2, "point"), (t0 + raise_t + hold + 0.3, "point"),
                     (t0 + raise_t + hold + 0.7, "relaxed")])
    A.look(spot, w)
    st.actor()
    mode = str(rng.choice(["look", "look_and_point"]))
    r0 = t0 + st.delay + 0.1
    wl = pulse(t, r0, R.s(0.5), hold + 0.2, R.s(0.6))
    # Beyond what the neck turns, the torso twists toward the spot.
    rel = R.body(spot)
    turn = np.arctan2(rel[0], rel[2])
    R.bend(0.0 * wl, twist=np.clip(turn, -1.0, 1.0) * 0.55 * wl, hips=0.0)
    R.c.yaw = R.c.yaw + np.clip(turn, -1.0, 1.0) * 0.25 * wl
    R.look(spot, wl)
    if mode == "look_and_point":
        arm = "left" if turn > 0 else "right"
        wp = pulse(t, r0 + 0.25, R.s(0.5), hold * 0.7, R.s(0.6))
        rs = R.world(((0.18 if arm == "left" else -0.18) * R.scale, 0.82 * R.subject.height, 0.0))
        R.reach(arm, rs + (spot - rs) / np.linalg.norm(spot - rs) * 0.6 * R.subject.height / 1.7, wp,
                palm=[0.0, -1.0, 0.0])
        R.hand(arm, [(0, "relaxed"), (r0 + 0.4, "point"), (r0 + hold + 0.6, "point"), (r0 + hold + 1.0, "relaxed")])
    return mode, r0 + hold + 1.2


def bow(st: Stage, rng: np.random.Generator) -> tuple[str, float]:
    A, R, t = st.A, st.R, st.t
    t0 = rng.uniform(0.2, 0.9)
    down, hold, up = A.s(rng.uniform(0.5, 0.8)), A.s(rng.uniform(0.3, 0.9)), A.s(rng.uniform(0.5, 0.8))
    depth = rng.uniform(0.5, 0.9)
    w = pulse(t, t0, down, hold, up)
    A.bend(depth * w, hips=0.6)
    A.c.neck[:, 0] += 0.3 * w
    for side in ("left", "right"):
        A.arm_local(side, (0.0, 0.0, 0.05 * A.scale), w)
    st.actor()
    mode = str(rng.choice(["shallow", "deep"]))
    r0 = t0 + st.delay + 0.2
    rdepth = depth * (rng.uniform(0.55, 0.7) if mode == "shallow" else rng.uniform(0.95, 1.2))
    wr = pulse(t, r0, R.s(0.6), hold, R.s(0.65))
    R.bend(rdepth * wr, hips=0.6)
    R.c.neck[:, 0] += 0.3 * wr
    hands_front = rng.random() < 0.5
    for side, sg in (("left", 1.0), ("right", -1.0)):
        if hands_front:
            R.arm_local(side, (-sg * 0.12 * R.scale, 0.05, 0.12 * R.scale), wr)
    return mode, r0 + down + hold + up + 0.5


def finger_guessing(st: Stage, rng: np.random.Generator) -> tuple[str, float]:
    A, R, t = st.A, st.R, st.t
    t0 = rng.uniform(0.2, 0.7)
    beats = 3
    period = 1.0 / (rng.uniform(1.8, 2.4) * A.subject.tempo)
    reveal = t0 + beats * period
    show = rng.uniform(0.7, 1.1)
    actor_shape = str(rng.choice(list(RPS)))
    mode = str(rng.choice(list(RPS)))

    def play(P: Person, start: float, shape: str, per: float) -> None:
        w = ramp(t, start - 0.35, 0.35) * (1 - ramp(t, start + beats * per + show, 0.5))
        front = P.world((-0.05 * P.scale, 0.7 * P.subject.height, 0.32 * P.scale))
        pump = np.where(t < start + beats * per,
                        -0.09 * P.scale * np.sin(np.pi * np.clip((t - start) / per, 0, beats)) ** 2, 0.0)
        P.reach("right", front + np.outer(pump, [0, 1, 0]), w, palm=[0.0, -0.3, 0.0] + (P.world((1, 0, 0)) - P.origin))
        P.hand("right", [(0, "relaxed"), (start - 0.2, "fist"), (start + beats * per - 0.05, "fist"),
                         (start + beats * per + 0.1, RPS[shape]), (start + beats * per + show, RPS[shape]),
                         (start + beats * per + show + 0.4, "relaxed")], transition=0.15)

    play(A, t0, actor_shape, period)
    A.look(R.world((0, 0.75 * R.subject.height, 0.3)), ramp(t, t0 - 0.4, 0.3))
    st.actor()
    # The reactor joins the actor's count a little late and catches up by the reveal.
    r_start = t0 + min(st.delay, 0.25)
    r_period = (reveal - r_start) / beats
    play(R, r_start, mode, r_period)
    R.look(A.world((0, 0.75 * A.subject.height, 0.3)), ramp(t, r_start - 0.3, 0.3))
    return mode, reveal + show + 0.6
