"""Attacks and the reactor's defence: punch (dodge left/right or block), push (staggers
back), kick (steps back). The defence is aimed from the actor's actual strike."""

from __future__ import annotations

import numpy as np

from marrs.synth.curves import pulse, ramp
from marrs.synth.stage import J, Stage, palm_point


def punch(st: Stage, rng: np.random.Generator) -> tuple[str, float]:
    A, R, t = st.A, st.R, st.t
    fwd = (R.origin - A.origin) / st.distance
    t0 = rng.uniform(0.2, 0.9)
    windup = A.s(rng.uniform(0.35, 0.5)) + st.delay * 0.5
    strike = t0 + windup
    ext = A.s(rng.uniform(0.18, 0.28))
    # Guard up, a small step in, then the right fist drives at the reactor's head.
    guard = ramp(t, t0 - 0.4, 0.4)
    for side, sg in (("left", 1.0), ("right", -1.0)):
        A.arm_local(side, (-sg * 0.08, 0.42 * A.scale, 0.22 * A.scale), guard)
        A.hand(side, [(0, "relaxed"), (t0, "fist")])
    A.step(t0, (0.0, 0.12 * A.scale), windup, lift=0.04)
    head0 = R.world((0.0, 0.92 * R.subject.height, 0.0))
    aim = head0 - fwd * 0.12 * R.scale  # the fist stops at the face's surface
    wp = ramp(t, strike, ext) * (1 - ramp(t, strike + ext + 0.15, A.s(0.35)))
    A.reach("right", aim, wp, palm=[0.0, -1.0, 0.0], pole=[-1.0, -0.3, -0.4])
    A.bend(0.12 * wp, twist=0.25 * wp, hips=0.2)
    A.look(head0, guard)
    _, apos = st.actor()
    fist = palm_point(apos, "right")
    mode = str(rng.choice(["dodge_left", "dodge_right", "block"]))
    r0 = t0 + st.delay
    dur = R.s(rng.uniform(0.3, 0.4))
    w = ramp(t, r0, dur) * (1 - ramp(t, strike + ext + 0.5, R.s(0.6)))
    if mode == "block":
        # Forearms up between the fist and the face.
        guard = head0 - fwd * 0.2 * R.scale - [0.0, 0.04, 0.0]
        across = np.cross([0.0, 1.0, 0.0], -fwd)  # the reactor's left
        for side, sg in (("left", 1.0), ("right", -1.0)):
            R.reach(side, guard + across * sg * 0.07 * R.scale, w, palm=-fwd, pole=[sg * 0.6, -1.0, -0.2])
            R.hand(side, [(0, "relaxed"), (r0 + 0.15, "fist"), (strike + ext + 0.8, "relaxed")])
        R.bend(0.12 * w, hips=0.2)
        R.crouch(0.04 * R.scale * w)
    else:
        # Away from the punch path: the reactor's own left or right.
        sg = 1.0 if mode == "dodge_left" else -1.0
        R.bend(0.1 * w, lean=sg * 0.45 * w, hips=0.15)
        R.step(r0, (sg * 0.16 * R.scale, -0.05 * R.scale), dur * 1.3, lead="left" if sg > 0 else "right",
               lift=0.04)
        for side in ("left", "right"):
            R.arm_local(side, (0.0, 0.2 * R.scale, 0.12 * R.scale), w * 0.6)
    R.look(fist, ramp(t, r0, 0.3) * 0.6)
    return mode, strike + ext + 1.1


def push(st: Stage, rng: np.random.Generator) -> tuple[str, float]:
    A, R, t = st.A, st.R, st.t
    fwd = (R.origin - A.origin) / st.distance
    t0 = rng.uniform(0.2, 0.8)
    reach = A.s(rng.uniform(0.45, 0.65))
    contact = t0 + reach
    chest = R.world((0.0, 0.72 * R.subject.height, 0.0)) - fwd * 0.13 * R.scale
    mode = str(rng.choice(["one_step", "two_steps"]))
    back = (0.22 if mode == "one_step" else 0.42) * R.scale * rng.uniform(0.9, 1.2)
    shove = A.s(0.3)
    # The actor steps in and drives both palms into the chest, following it a little.
    A.step(t0, (0.0, 0.1 * A.scale), reach, lift=0.04)
    follow = ramp(t, contact, shove)[:, None] * fwd * 0.12
    wa = ramp(t, t0, reach) * (1 - ramp(t, contact + shove, A.s(0.5)))
    for side, sg in (("left", 1.0), ("right", -1.0)):
        lat = np.cross([0.0, 1.0, 0.0], fwd) * sg * 0.12 * R.scale
        A.reach(side, chest + lat + follow, wa, palm=fwd, pole=[sg * 0.6, -1.0, -0.3])
        A.hand(side, [(0, "relaxed"), (t0 + 0.2, "flat"), (contact + shove + 0.3, "relaxed")])
    A.bend(0.15 * wa, hips=0.3)
    A.look(chest, ramp(t, t0 - 0.2, 0.3))
    st.actor()
    # Physical: the reactor's chest gives at contact; the arms react after the delay.
    hit = ramp(t, contact, 0.25) * (1 - ramp(t, contact + 0.5, 0.8))
    R.bend(-0.28 * hit, hips=0.6)
    steps = 1 if mode == "one_step" else 2
    span = R.s(0.45)
    for k in range(steps):
        R.step(contact + 0.05 + k * span, (0.0, -back / steps), span, lead="left" if k % 2 else "right")
    wr = pulse(t, contact + st.delay, R.s(0.3), 0.4, R.s(0.6))
    for side, sg in (("left", 1.0), ("right", -1.0)):
        R.arm_local(side, (sg * 0.15 * R.scale, 0.3 * R.scale, 0.2 * R.scale), wr)
        R.hand(side, [(0, "relaxed"), (contact + st.delay + 0.2, "open"), (contact + 1.4, "relaxed")])
    R.look(A.origin + [0, 0.9 * A.subject.height, 0], ramp(t, contact + st.delay, 0.3))
    return mode, contact + 0.05 + steps * span + 0.6


def kick(st: Stage, rng: np.random.Generator) -> tuple[str, float]:
    A, R, t = st.A, st.R, st.t
    t0 = rng.uniform(0.2, 0.8)
    chamber = A.s(rng.uniform(0.3, 0.45))
    ext = A.s(rng.uniform(0.2, 0.3))
    strike = t0 + chamber
    # Right knee up, then the foot drives forward at the reactor's middle.
    hip_h = A.rig.pelvis_height
    knee_up = A.world((-0.1 * A.scale, hip_h * 0.55, 0.28 * A.scale))
    reach = min(st.distance - 0.15, 0.85 * (A.rig.leg["right"][0] + A.rig.leg["right"][1]))
    strike_pt = A.world((-0.08 * A.scale, hip_h * 0.75, reach))
    rest = A.c.ankle["right"].copy()
    up = ramp(t, t0, chamber)
    out = ramp(t, strike, ext) * (1 - ramp(t, strike + ext + 0.1, A.s(0.3)))
    down = ramp(t, strike + ext + 0.35, A.s(0.35))
    path = rest * (1 - up)[:, None] + (knee_up * (1 - out)[:, None] + strike_pt * out[:, None]) * up[:, None]
    path = path * (1 - down)[:, None] + rest * down[:, None]
    A.c.ankle["right"] = path
    A.bend(-0.25 * up * (1 - down), hips=0.7)
    for side, sg in (("left", 1.0), ("right", -1.0)):
        A.arm_local(side, (sg * 0.1, 0.35 * A.scale, 0.18 * A.scale), up * (1 - down))
        A.hand(side, [(0, "relaxed"), (t0, "fist")])
    A.look(R.world((0, 0.9 * R.subject.height, 0)), np.ones_like(t) * 0.8)
    _, apos = st.actor()
    mode = str(rng.choice(["step_back", "step_back_block"]))
    r0 = t0 + st.delay
    back = (0.35 if mode == "step_back" else 0.22) * R.scale * rng.uniform(0.9, 1.15)
    R.step(r0, (0.0, -back), R.s(0.45), lead=str(rng.choice(["left", "right"])))
    R.bend(-0.12 * ramp(t, r0, 0.3) * (1 - ramp(t, strike + 0.6, 0.5)) + 0.0, hips=0.5)
    if mode == "step_back_block":
        wb = ramp(t, r0 + 0.05, R.s(0.3)) * (1 - ramp(t, strike + ext + 0.4, R.s(0.5)))
        for side, sg in (("left", 1.0), ("right", -1.0)):
            R.arm_local(side, (-sg * 0.1, 0.12 * R.scale, 0.3 * R.scale), wb)
            R.hand(side, [(0, "relaxed"), (r0 + 0.2, "fist"), (strike + 1.0, "relaxed")])
        R.bend(0.25 * wb, hips=0.4)
    R.look(apos[:, J["right_foot"]], ramp(t, r0, 0.3) * 0.5)
    return mode, strike + ext + 1.0
