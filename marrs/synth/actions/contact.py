"""Interactions where hands meet: handshake, high-five, hug, giving, cheers.

Each function scripts the actor, reads the actor's actual hand positions, then scripts
the reactor toward them after the reaction delay. Returns (mode, end time [s]).
"""

from __future__ import annotations

import numpy as np

from marrs.synth.curves import pulse, ramp
from marrs.synth.stage import J, Stage, oscillate, palm_point


def handshake(st: Stage, rng: np.random.Generator) -> tuple[str, float]:
    A, R, t = st.A, st.R, st.t
    h = A.subject.height
    t0 = rng.uniform(0.2, 0.9)
    reach, shake = A.s(rng.uniform(0.6, 0.9)), A.s(rng.uniform(0.9, 1.5))
    meet = st.between(0.5 + rng.uniform(-0.05, 0.05), rng.uniform(0.6, 0.66) * h, rng.uniform(-0.06, 0.04))
    freq, amp = rng.uniform(2.0, 3.0), rng.uniform(0.025, 0.04)
    hold_end = t0 + reach + shake
    w = ramp(t, t0, reach) * (1 - ramp(t, hold_end, A.s(0.6)))
    target = meet + np.outer(oscillate(t, t0 + reach, shake, freq, amp), [0, 1, 0])
    A.reach("right", target, w, palm=A.world((1.0, 0.0, 0.0)) - A.origin)
    A.hand("right", [(0, "relaxed"), (t0 + reach * 0.5, "flat"), (t0 + reach, "grip"),
                     (hold_end + 0.1, "grip"), (hold_end + 0.5, "relaxed")])
    A.look(st.R.origin + [0, R.subject.height * 0.92, 0], ramp(t, t0 - 0.3, 0.4))
    A.bend(0.1 * w)
    _, apos = st.actor()
    mode = str(rng.choice(["one_hand", "two_hands"]))
    r0 = t0 + st.delay
    actor_palm = palm_point(apos, "right")
    # Palms touch: the reactor's palm sits a few cm from the actor's, on its own side.
    toward_r = (R.origin - A.origin) / np.linalg.norm(R.origin - A.origin)
    wr = ramp(t, r0, R.s(0.7)) * (1 - ramp(t, hold_end + st.delay * 0.5, R.s(0.6)))
    R.reach("right", actor_palm + 0.03 * toward_r, wr, palm=-toward_r * 0.2 + R.world((1.0, 0, 0)) - R.origin)
    R.hand("right", [(0, "relaxed"), (r0 + 0.3, "flat"), (r0 + R.s(0.7), "grip"),
                     (hold_end + 0.2, "grip"), (hold_end + 0.6, "relaxed")])
    if mode == "two_hands":
        w2 = ramp(t, r0 + 0.3, R.s(0.6)) * (1 - ramp(t, hold_end, R.s(0.5)))
        R.reach("left", actor_palm + 0.03 * toward_r + [0, 0.07, 0], w2, palm=[0, -1, 0])
        R.hand("left", [(0, "relaxed"), (r0 + 0.8, "flat"), (hold_end + 0.5, "relaxed")])
    R.look(A.origin + [0, h * 0.92, 0], ramp(t, r0, 0.4))
    R.bend(0.12 * ramp(t, r0, 0.6) * (1 - ramp(t, hold_end, 0.6)))
    return mode, hold_end + 0.7


def high_five(st: Stage, rng: np.random.Generator) -> tuple[str, float]:
    A, R, t = st.A, st.R, st.t
    h = A.subject.height
    both = rng.random() < 0.35
    t0 = rng.uniform(0.2, 0.9)
    up = A.s(rng.uniform(0.65, 0.9))
    hit = t0 + up + A.s(rng.uniform(0.3, 0.6))
    fwd = (R.origin - A.origin) / np.linalg.norm(R.origin - A.origin)
    height = rng.uniform(0.9, 1.0) * h
    sides = ("right", "left") if both else ("right",)
    for side in sides:
        lat = -0.18 if side == "right" else 0.18
        raised = st.between(0.3, height, lat)
        contact = st.between(0.5, height, lat * 0.8)
        path = raised[None] + ramp(t, hit - 0.2, 0.2)[:, None] * (contact - raised) * (1 - ramp(t, hit, 0.3))[:, None]
        w = ramp(t, t0, up) * (1 - ramp(t, hit + 0.4, A.s(0.75)))
        A.reach(side, path, w, palm=fwd, pole=[-0.5 if side == "right" else 0.5, -1, -0.4])
        A.hand(side, [(0, "relaxed"), (t0 + up, "open"), (hit + 0.6, "open"), (hit + 1.0, "relaxed")])
    _, apos = st.actor()
    r0 = t0 + st.delay
    if both:
        mode = "both_hands"
        pairs = (("right", "left"), ("left", "right"))
    else:
        mode = str(rng.choice(["mirror", "same_hand"]))
        pairs = (("right", "left" if mode == "mirror" else "right"),)
    for a_side, r_side in pairs:
        ap = palm_point(apos, a_side)
        wr = ramp(t, r0, R.s(0.7)) * (1 - ramp(t, hit + 0.4 + st.delay * 0.5, R.s(0.75)))
        R.reach(r_side, ap + 0.03 * fwd, wr, palm=-fwd, pole=[0.5 if r_side == "left" else -0.5, -1, -0.4])
        R.hand(r_side, [(0, "relaxed"), (r0 + 0.4, "open"), (hit + 0.7, "open"), (hit + 1.1, "relaxed")])
    R.look(A.origin + [0, h * 0.95, 0], ramp(t, r0, 0.4))
    return mode, hit + 1.0


def hug(st: Stage, rng: np.random.Generator) -> tuple[str, float]:
    A, R, t = st.A, st.R, st.t
    t0 = rng.uniform(0.2, 0.7)
    approach = A.s(rng.uniform(0.7, 1.0))
    gap = 0.34 * (A.scale + R.scale) / 2
    # Each walks half the way to a pelvis gap of `gap`.
    walk = (st.distance - gap) / 2
    A.step(t0, (0.0, walk), approach)
    r0 = t0 + st.delay
    R.step(r0, (0.0, walk), R.s(0.8))
    embrace = max(t0 + approach, r0 + R.s(0.8))
    hold = rng.uniform(0.8, 1.4)
    release = embrace + hold
    mode = str(rng.choice(["over_shoulders", "around_waist"]))
    # The actor wraps around the reactor's upper back; heights from the reactor.
    rh, ah = R.subject.height, A.subject.height
    a_center = A.origin + (R.origin - A.origin) * (walk + gap) / st.distance
    r_center = R.origin + (A.origin - R.origin) * (walk + gap) / st.distance
    fwd = (R.origin - A.origin) / st.distance
    left = np.cross([0.0, 1.0, 0.0], fwd)
    w = ramp(t, embrace - 0.5, 0.6) * (1 - ramp(t, release, A.s(0.6)))
    for side, sg in (("left", 1.0), ("right", -1.0)):
        behind = a_center + fwd * 0.10 * R.scale + left * sg * 0.07 + [0, 0.74 * rh, 0]
        A.reach(side, behind, w, palm=-fwd, pole=[sg * 1.0, 0.0, -0.3])
        A.hand(side, [(0, "relaxed"), (embrace - 0.1, "cup"), (release + 0.3, "relaxed")])
    A.bend(0.1 * w, hips=0.3)
    _, apos = st.actor()
    wr = ramp(t, embrace - 0.4 + st.delay * 0.3, 0.6) * (1 - ramp(t, release + st.delay * 0.5, R.s(0.6)))
    for side, sg in (("left", 1.0), ("right", -1.0)):
        lat = -left * sg  # the reactor's own left is the actor's right
        height = 0.76 * ah if mode == "over_shoulders" else 0.6 * ah
        behind = r_center - fwd * 0.10 * A.scale + lat * 0.08 + [0, height, 0]
        R.reach(side, behind, wr, palm=fwd, pole=[sg * 1.0, -0.3 if mode == "around_waist" else 0.2, -0.3])
        R.hand(side, [(0, "relaxed"), (embrace, "cup"), (release + 0.3, "relaxed")])
    R.bend(0.1 * wr, hips=0.3)
    R.look(apos[:, J["head"]] + [0, 0, 0], 0.5 * wr)
    return mode, release + 0.8


def give(st: Stage, rng: np.random.Generator) -> tuple[str, float]:
    A, R, t = st.A, st.R, st.t
    h = A.subject.height
    t0 = rng.uniform(0.2, 0.8)
    offer = A.s(rng.uniform(0.6, 0.9))
    spot = st.between(rng.uniform(0.45, 0.55), rng.uniform(0.56, 0.68) * h, rng.uniform(-0.15, 0.05))
    fwd = (R.origin - A.origin) / st.distance
    r0 = t0 + st.delay
    grasp = max(t0 + offer, r0 + R.s(0.8)) + 0.15
    release = grasp + rng.uniform(0.3, 0.6)
    wa = ramp(t, t0, offer) * (1 - ramp(t, release, A.s(0.6)))
    A.reach("right", spot, wa, palm=[0.0, 1.0, 0.0] + 0.3 * fwd)  # holding it out, palm up
    A.hand("right", [(0, "cup"), (release, "cup"), (release + 0.25, "open"), (release + 0.9, "relaxed")])
    A.look(spot, ramp(t, t0, 0.4) * (1 - ramp(t, release + 0.3, 0.5)))
    _, apos = st.actor()
    mode = str(rng.choice(["right_hand", "left_hand"]))
    side = mode.split("_")[0]
    obj = palm_point(apos, "right") + [0.0, 0.06, 0.0]  # the object sits on the palm
    take = ramp(t, r0, R.s(0.8)) * (1 - ramp(t, release + 0.1, R.s(0.7)))
    pull = ramp(t, release + 0.1, R.s(0.7))
    # After the grasp the hand brings the object to the reactor's chest.
    keep = R.world((0.0, 0.68 * R.subject.height, 0.3 * R.scale))
    path = obj * (1 - pull)[:, None] + keep * pull[:, None]
    R.reach(side, path, np.maximum(take, pull * (1 - ramp(t, release + 1.0, R.s(0.6)))),
            palm=[0.0, -1.0, 0.0] + 0.2 * fwd)
    R.hand(side, [(0, "relaxed"), (r0 + 0.3, "open"), (grasp, "open"), (grasp + 0.2, "grip"),
                  (release + 1.2, "grip")])
    R.look(obj, ramp(t, r0, 0.4) * (1 - ramp(t, release + 0.5, 0.5)))
    R.bend(0.15 * take)
    return mode, release + 1.2


def cheers(st: Stage, rng: np.random.Generator) -> tuple[str, float]:
    A, R, t = st.A, st.R, st.t
    h = A.subject.height
    t0 = rng.uniform(0.2, 0.8)
    lift = A.s(rng.uniform(0.5, 0.8))
    clink = t0 + lift + 0.1
    fwd = (R.origin - A.origin) / st.distance
    spot = st.between(0.5, rng.uniform(0.68, 0.8) * h, rng.uniform(-0.1, 0.05))
    drink = clink + rng.uniform(0.3, 0.5)
    mode = str(rng.choice(["drink", "no_drink"]))
    # Both hold cups from the start, at chest height in front.
    wa = ramp(t, t0, lift) * (1 - ramp(t, drink, A.s(0.4)))
    A.reach("right", spot, wa, palm=np.cross([0, 1, 0], fwd))
    A.arm_local("right", (0.05, 0.2 * A.scale, 0.25 * A.scale), np.ones_like(t))
    A.hand("right", [(0, "cup")])
    _, apos = st.actor()
    cup = palm_point(apos, "right")
    r0 = t0 + st.delay
    wr = ramp(t, r0, R.s(0.6)) * (1 - ramp(t, drink + st.delay, R.s(0.4)))
    R.reach("right", cup + 0.08 * fwd, wr, palm=np.cross([0, 1, 0], -fwd))
    R.arm_local("right", (0.05, 0.2 * R.scale, 0.25 * R.scale), np.ones_like(t))
    R.hand("right", [(0, "cup")])
    if mode == "drink":
        mouth = R.world((0.0, 0.88 * R.subject.height, 0.12 * R.scale))
        wd = pulse(t, drink + st.delay, R.s(0.4), 0.6, R.s(0.4))
        R.c.reach["right"] = np.maximum(R.c.reach["right"], wd)
        R.palm_target["right"] = R.palm_target["right"] * (1 - wd[:, None]) + mouth * wd[:, None]
        R.bend(-0.08 * wd)
    R.look(cup, ramp(t, r0, 0.3) * (1 - ramp(t, drink, 0.4)))
    return mode, drink + 1.6
