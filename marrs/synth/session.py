"""Sessions: minutes of two people idling, walking up and away at varied distances and
angles, doing the interactions in random order with random gaps, and starting a handshake
or a punch and thinking better of it.

A session is a chain of segments, each scripted on its own stage with the verbs and the
interaction scripts the clips use. Each person is carried from one segment's end to the
next one's start (pelvis, heading and both feet exactly where they were), and consecutive
segments are joined by a cross-fade of FADE frames while both stand at rest there
(rotations interpolated as quaternions), so the feet stay planted across the seams.

An aborted start plays the interaction's own script on warped times: forward until the
actor turns back part-way through its move, then backward to where it began. The reactor
runs the same script on times that turn back its reaction delay later: it has begun to
answer, then settles. While the actor idles, the reactor only sways (its idle motion).
"""

from __future__ import annotations

import copy
from dataclasses import dataclass, field

import numpy as np

from marrs.rotations import axis_angle_to_quaternion, quaternion_to_axis_angle, rot_y
from marrs.skeleton import JOINT_INDEX, TRANSL_ROW
from marrs.synth.actions import ACTIONS, Action, action
from marrs.synth.curves import FPS, pulse, smoothstep, times
from marrs.synth.rig import SIDES
from marrs.synth.stage import Person, Stage, Subject, palm_point

FADE = 15  # frames of cross-fade between segments (0.5 s)
SCRIPT_FRAMES = 240  # an interaction script's stage (8 s); every script ends well inside
SLACK = 1.0  # [s] kept after an interaction's end: its reactor settles before the next fade
STEP_S, STRIDE = 0.6, 0.35  # one walking step [s] (at tempo 1) and its length [m]
MAX_TURN = 0.7  # [rad] turned in one step
ABORTABLE = ("handshake", "punch")
MAX_SECONDS = 300.0
ITEM_SECONDS = 12.0  # [s] an approach, an interaction, maybe a retreat, and the least gap
MIN_SECONDS = 60.0


def wrap(angle: float) -> float:
    return float((angle + np.pi) % (2 * np.pi) - np.pi)


def heading(src: np.ndarray, dst: np.ndarray) -> float:
    """The yaw that faces from src to dst, both (x, z); yaw 0 faces +z."""
    d = np.asarray(dst, dtype=np.float64) - np.asarray(src, dtype=np.float64)
    return float(np.arctan2(d[0], d[1]))


@dataclass
class Place:
    """Where a person stands: pelvis (x, z) without its idle sway, heading, and the feet."""

    xz: np.ndarray
    yaw: float
    ankle: dict = field(default_factory=dict)  # side -> (3,) world ankle position
    foot_yaw: dict = field(default_factory=dict)  # side -> [rad]


@dataclass
class Segment:
    actor: np.ndarray  # (n, 56, 3)
    reactor: np.ndarray
    note: dict  # kind and what it holds (action, mode, delay, ...)


def person(subject: Subject, place: Place, t: np.ndarray, rng: np.random.Generator) -> Person:
    """A person at `place` over times `t`, the feet where the place has them."""
    p = Person(subject, len(t), place.xz, place.yaw, rng, t=t)
    for s in SIDES:
        if s in place.ankle:
            p.c.ankle[s] = np.tile(place.ankle[s], (len(t), 1))
            p.c.foot_yaw[s] = np.full(len(t), place.foot_yaw[s])
    return p


def end_place(p: Person) -> Place:
    """Where a solved person ends (call after pose())."""
    c = p.c
    return Place(c.pelvis[-1, [0, 2]] - p.sway_xz[-1], float(c.yaw[-1]),
                 {s: c.ankle[s][-1].copy() for s in SIDES}, {s: float(c.foot_yaw[s][-1]) for s in SIDES})


# -- walking ----------------------------------------------------------------------------
def plan_walk(place: Place, target: np.ndarray, final_yaw: float) -> list[tuple[np.ndarray, float]]:
    """Steps (world (dx, dz) [m], turn [rad]) from `place` to stand at `target` facing
    `final_yaw`: far walks face the way (turn, walk, turn back); short ones side- or
    back-step facing on."""
    delta = np.asarray(target, dtype=np.float64) - place.xz
    dist = float(np.linalg.norm(delta))
    travel = place.yaw
    if dist > 1.0 and abs(wrap(heading(place.xz, target) - place.yaw)) > 0.6:
        travel = heading(place.xz, target)
    steps: list[tuple[np.ndarray, float]] = []
    for turn in (wrap(travel - place.yaw), None, wrap(final_yaw - travel)):
        if turn is None:
            if dist > 0.03:
                n = int(np.ceil(dist / STRIDE))
                steps += [(delta / n, 0.0)] * n
        elif abs(turn) > 0.05:
            n = int(np.ceil(abs(turn) / MAX_TURN))
            steps += [(np.zeros(2), turn / n)] * n
    return steps


def walk(p: Person, start: float, steps: list[tuple[np.ndarray, float]]) -> float:
    """Take the planned steps from `start` [s]; returns when the last one ends."""
    dur = p.s(STEP_S)
    now = start
    for k, (d, turn) in enumerate(steps):
        body = rot_y(p.yaw0).T @ np.array([d[0], 0.0, d[1]])
        p.step(now, (body[0], body[2]), dur, turn=turn, lead="right" if k % 2 == 0 else "left", lift=0.06)
        now += dur
    return now


def walk_seconds(subject: Subject, steps: list) -> float:
    return len(steps) * STEP_S / subject.tempo


# -- segments ---------------------------------------------------------------------------
class Session:
    """Builds one session segment by segment; `a`, `r` are where the people stand now."""

    def __init__(self, actor: Subject, reactor: Subject, rng: np.random.Generator):
        self.actor, self.reactor, self.rng = actor, reactor, rng
        r_yaw = float(rng.uniform(-np.pi, np.pi))
        self.r = Place(np.zeros(2), r_yaw)
        self.a = self._spot(float(rng.uniform(2.0, 3.5)), float(rng.uniform(-0.7, 0.7)), 0.2)
        self.segments: list[Segment] = []
        self.size = (actor.height + reactor.height) / (2 * 1.7)

    def _spot(self, distance: float, bearing: float, yaw_spread: float) -> Place:
        """A place for the actor `distance` [m] from the reactor, `bearing` [rad] off the
        reactor's forward, facing the reactor give or take `yaw_spread` [rad]."""
        xz = self.r.xz + distance * np.array([np.sin(self.r.yaw + bearing), np.cos(self.r.yaw + bearing)])
        return Place(xz, heading(xz, self.r.xz) + float(self.rng.uniform(-yaw_spread, yaw_spread)))

    def _pair(self, t: np.ndarray, rng: np.random.Generator | None = None) -> tuple[Person, Person]:
        rng = rng or self.rng
        return person(self.actor, self.a, t, rng), person(self.reactor, self.r, t, rng)

    def _add(self, A: Person, R: Person, note: dict, frames: int | None = None,
             a_pose: np.ndarray | None = None) -> None:
        a_pose = A.pose() if a_pose is None else a_pose
        r_pose = R.pose()
        n = frames or len(a_pose)
        self.segments.append(Segment(a_pose[:n], r_pose[:n], note))
        self.a, self.r = end_place(A), end_place(R)

    def idle(self, seconds: float) -> None:
        """Both stand; the actor glances about now and then, the reactor watches it."""
        rng = self.rng
        t = times(max(round(seconds * FPS), 2 * FADE + 1))
        A, R = self._pair(t)
        for _ in range(int(rng.integers(0, 1 + int(seconds // 4)))):
            t0 = rng.uniform(0.0, max(seconds - 2.0, 0.1))
            A.c.neck[:, 2] += pulse(t, t0, 0.6, rng.uniform(0.3, 1.5), 0.6) * rng.uniform(-0.7, 0.7)
        R.look(A.origin + [0.0, 0.92 * self.actor.height, 0.0], np.full(len(t), 0.5))
        self._add(A, R, {"kind": "idle"})

    def move(self, target: Place, kind: str) -> None:
        """The actor walks to `target`; the reactor turns to face it if it must."""
        rng = self.rng
        a_steps = plan_walk(self.a, target.xz, target.yaw)
        want = heading(self.r.xz, target.xz) + float(rng.uniform(-0.1, 0.1))
        r_steps = plan_walk(self.r, self.r.xz, want) if abs(wrap(want - self.r.yaw)) > 0.15 else []
        a_time = walk_seconds(self.actor, a_steps)
        r_start = float(rng.uniform(0.3, 0.7)) * a_time + 0.3
        seconds = max(0.3 + a_time, r_start + walk_seconds(self.reactor, r_steps)) + 0.8
        t = times(round(seconds * FPS))
        A, R = self._pair(t)
        walk(A, 0.3, a_steps)
        walk(R, r_start, r_steps)
        R.look(A.origin + [0.0, 0.92 * self.actor.height, 0.0], np.full(len(t), 0.3))
        self._add(A, R, {"kind": kind, "distance": round(float(np.linalg.norm(target.xz - self.r.xz)), 3)})

    def interact(self, act: Action) -> None:
        rng = self.rng
        delay = float(rng.uniform(0.15, 0.40))
        A, R = self._pair(times(SCRIPT_FRAMES))
        st = Stage.of(rng, A, R, delay)
        mode, end = act.script(st, rng)
        a_pose, _ = st.actor()
        frames = min(SCRIPT_FRAMES, round((end + SLACK) * FPS))
        self._add(A, R, {"kind": "interaction", "action": act.name, "label": act.label, "mode": mode,
                         "delay": round(delay, 4), "distance": round(st.distance, 4)}, frames, a_pose)

    def abort(self, act: Action) -> None:
        """The actor starts `act` and withdraws; the reactor starts to answer, then settles."""
        delay = float(self.rng.uniform(0.15, 0.40))
        state = np.random.default_rng(self.rng.integers(2 ** 63))  # every run draws the same numbers

        def run(t: np.ndarray) -> tuple[Person, Person, Stage]:
            rng = copy.deepcopy(state)
            A, R = self._pair(t, rng)
            st = Stage.of(rng, A, R, delay)
            act.script(st, rng)
            return A, R, st

        # A full run finds when the reactor starts to answer; the actor turns back (script
        # time `turn`) so that the reactor has been answering 0.2-0.4 s when it sees that.
        probe_r = run(times(SCRIPT_FRAMES))[1]
        onset = _onset(probe_r.positions(probe_r.pose()))
        turn = max(onset + float(self.rng.uniform(0.2, 0.4)) - delay, 0.3)
        # The reactor's script runs on times that turn back a reaction delay later (its
        # actor copy too, so it answers what it has seen so far of the move).
        t = times(round((2 * _warp_centre(turn + delay) + 0.8) * FPS))
        A, _, st = run(warp(t, turn))
        a_pose, _ = st.actor()
        _, R, _ = run(warp(t, turn + delay))
        self._add(A, R, {"kind": "aborted", "action": act.name, "label": act.label, "delay": round(delay, 4),
                         "turn_frame": round(_warp_centre(turn) * FPS)}, a_pose=a_pose)


def _onset(positions: np.ndarray, moved: float = 0.08) -> float:
    """When [s] the right palm or the head first moves `moved` [m] from where it started."""
    pts = np.stack([palm_point(positions, "right"), positions[:, JOINT_INDEX["head"]]], 1)
    far = np.linalg.norm(pts - pts[:1], axis=-1).max(1) > moved
    return float(np.argmax(far)) / FPS if far.any() else 0.0


WARP_H = 0.15  # [s] the turn-back's rounding


def _warp_centre(peak: float) -> float:
    """The time [s] at which `warp` reaches `peak`."""
    return float(np.sqrt((peak + WARP_H) ** 2 - WARP_H ** 2))


def warp(t: np.ndarray, peak: float) -> np.ndarray:
    """Script times that run forward from 0 to `peak` and back down at the same speed,
    turning smoothly (a hyperbola: velocity +1 -> -1 over about 2 WARP_H)."""
    c = _warp_centre(peak)
    f = lambda x: -np.sqrt((x - c) ** 2 + WARP_H ** 2)  # noqa: E731
    return f(t) - f(0.0)


# -- the whole session ------------------------------------------------------------------
def blend_poses(a: np.ndarray, b: np.ndarray, w: np.ndarray) -> np.ndarray:
    """Per frame (1 - w) a + w b of poses (n, 56, 3): rotations along the shorter quaternion
    path, translation linearly."""
    qa, qb = axis_angle_to_quaternion(a[:, :TRANSL_ROW]), axis_angle_to_quaternion(b[:, :TRANSL_ROW])
    qb = np.where(np.sum(qa * qb, -1, keepdims=True) < 0, -qb, qb)
    ww = w[:, None, None]
    q = (1 - ww) * qa + ww * qb
    out = np.empty_like(a)
    out[:, :TRANSL_ROW] = quaternion_to_axis_angle(q / np.linalg.norm(q, axis=-1, keepdims=True))
    out[:, TRANSL_ROW] = (1 - w)[:, None] * a[:, TRANSL_ROW] + w[:, None] * b[:, TRANSL_ROW]
    return out


def join(segments: list[Segment]) -> tuple[np.ndarray, np.ndarray, list[dict]]:
    """Concatenate segments with FADE-frame cross-fades: actor (T, 56, 3), reactor, and
    each segment's note with its [start, end) frames in the session."""
    w = smoothstep((np.arange(FADE) + 1.0) / (FADE + 1.0))
    a, r = segments[0].actor, segments[0].reactor
    notes = [{**segments[0].note, "start": 0, "end": len(a)}]
    for s in segments[1:]:
        k = len(a) - FADE
        a = np.concatenate([a[:k], blend_poses(a[k:], s.actor[:FADE], w), s.actor[FADE:]])
        r = np.concatenate([r[:k], blend_poses(r[k:], s.reactor[:FADE], w), s.reactor[FADE:]])
        notes.append({**s.note, "start": k, "end": k + len(s.actor)})
    return a.astype(np.float32), r.astype(np.float32), notes


def generate_session(actor: Subject, reactor: Subject, rng: np.random.Generator,
                     actions: tuple[Action, ...] = ACTIONS, aborts: tuple[int, int] = (1, 3),
                     seconds: tuple[float, float] = (MIN_SECONDS, MAX_SECONDS)
                     ) -> tuple[np.ndarray, np.ndarray, list[dict]]:
    """One session: every action of `actions` once in random order, between idle gaps and
    walks, with aborted starts (a count in `aborts`, inclusive) among them; its length in
    `seconds` (idle gaps shrink near the top, the last idle grows to reach the bottom).
    Returns actor (T, 56, 3), reactor (T, 56, 3) float32 and the segment notes."""
    s = Session(actor, reactor, rng)
    items: list[tuple[str, Action]] = [("interaction", actions[i]) for i in rng.permutation(len(actions))]
    for _ in range(int(rng.integers(aborts[0], aborts[1] + 1))):
        items.insert(int(rng.integers(0, len(items) + 1)), ("aborted", action(str(rng.choice(ABORTABLE)))))
    pace = float(rng.uniform(0.2, 1.0))  # how long this pair idles between things
    total = lambda: sum(len(g.actor) - FADE for g in s.segments) / FPS  # noqa: E731
    s.idle(float(rng.uniform(2.0, 6.0)))
    for k, (kind, act) in enumerate(items):
        lo, hi = act.distance
        s.move(s._spot(float(rng.uniform(lo, hi)) * s.size, float(rng.uniform(-0.6, 0.6)), 0.12), "approach")
        s.interact(act) if kind == "interaction" else s.abort(act)
        if rng.random() < 0.35:
            s.move(s._spot(float(rng.uniform(1.8, 3.5)), float(rng.uniform(-0.9, 0.9)), 0.2), "retreat")
        gap = float(rng.uniform(2.0, 2.0 + 12.0 * pace))
        ahead = ITEM_SECONDS * (len(items) - 1 - k)  # what the rest will take, about
        if total() + gap + ahead > seconds[1] - 10.0:
            gap = 2.0
        if k == len(items) - 1:
            gap = max(gap, seconds[0] - total() + 1.0)
        s.idle(gap)
    return join(s.segments)


def idle_spans(notes: list[dict]) -> list[tuple[int, int]]:
    """[start, end) frames where the actor idles: idle segments less their fades."""
    return [(n["start"] + FADE, n["end"] - FADE) for n in notes
            if n["kind"] == "idle" and n["end"] - n["start"] > 2 * FADE]


HANDS = (JOINT_INDEX["left_wrist"], JOINT_INDEX["right_wrist"])
