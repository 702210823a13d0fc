"""The session benchmark: a streaming model answers whole test sessions (minutes of idling,
walking, interactions and aborted starts), frame by frame as the controller feeds it, and
is judged against the real reactor of each session.

Figures (all from forward kinematics on the sessions' own subject skeletons):
- success: per interaction, the class check (marrs.synth.checks) on the interaction's
  segment window, for the generated and the real reactor;
- false reactions: the share of idle time (the actor idling, FADE frames of each seam and
  the first SETTLE_S of every idle span left out) in which the generated reactor's hands or
  root move more than the real reactors' ever do while idle. Motion is the displacement
  over MOTION_S (a palm's, the root's); the thresholds are the largest such displacement
  of the real reactors over all idle frames of the sessions evaluated;
- onset: per interaction, when the reactor's palms, head or root first move ONSET_M from
  where they were at the segment's start, generated minus real [s];
- drift: the horizontal root distance to the actor over time, generated against real
  (mean error, its trend in m/min, and the first and last minute's mean error);
- smoothness: body-joint step size at token boundaries over the step size inside tokens
  (real motion: about 1), and mean jerk, generated over real;
- re-anchorings of the stream.
"""

from __future__ import annotations

from collections import defaultdict
from pathlib import Path
from typing import Any

import h5py
import numpy as np
from tqdm import tqdm

from marrs.errors import DataError
from marrs.kinematics import forward_kinematics
from marrs.model.streaming import StreamingReactor
from marrs.skeleton import JOINT_INDEX as J
from marrs.synth.checks import check
from marrs.synth.curves import FPS
from marrs.synth.session import FADE, idle_spans
from marrs.synth.sessions import Recording, attributes, iter_sessions, session_keys
from marrs.synth.stage import palm_point

MOTION_S = 0.5  # [s] the span motion is measured over
SETTLE_S = 1.0  # [s] at the start of an idle span a reaction may still be settling
ONSET_M = 0.10  # [m] moved from the segment's start position = the reaction has begun
TARGETS = {"success": 0.90, "false_reaction_share": 0.02}


def stream(model, actor: np.ndarray, seed: int = 0, reanchor_distance: float | None = 1.5,
           reactor_start: np.ndarray | None = None) -> tuple[np.ndarray, int]:
    """The reactor a StreamingReactor gives for `actor` (T, 56, 3) pushed one frame at a
    time, as the controller does (re-anchoring on); (T, 56, 3) and its re-anchorings.
    `reactor_start` (56, 3): where the reactor stands when the stream begins."""

    s = StreamingReactor(model, seed=seed, reanchor_distance=reanchor_distance, reactor_start=reactor_start)
    out = [s.push(f) for f in actor]
    pad = (-len(actor)) % s.r
    out += [s.push(actor[-1]) for _ in range(pad)]
    return np.concatenate(out)[: len(actor)], s.reanchors


def _points(p: np.ndarray) -> dict[str, np.ndarray]:
    return {"left": palm_point(p, "left"), "right": palm_point(p, "right"), "root": p[:, 0],
            "head": p[:, J["head"]]}


def motion(p: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(hands, root) displacement [m] over MOTION_S ending at each frame, (T,) each; the
    first MOTION_S frames are 0."""
    k = round(MOTION_S * FPS)
    pts = _points(p)
    hands, root = np.zeros(len(p)), np.zeros(len(p))
    hands[k:] = np.maximum(*(np.linalg.norm(pts[s][k:] - pts[s][:-k], axis=-1) for s in ("left", "right")))
    root[k:] = np.linalg.norm(pts["root"][k:] - pts["root"][:-k], axis=-1)
    return hands, root


def onset(p: np.ndarray, start: int, end: int) -> int | None:
    """Frames after `start` until palms, head or root first move ONSET_M, or None."""
    pts = np.stack([v[start:end] for v in _points(p).values()], 1)  # (n, 4, 3)
    base = np.median(pts[:5], axis=0)
    far = np.linalg.norm(pts - base, axis=-1).max(1) > ONSET_M
    return int(np.argmax(far)) if far.any() else None


def idle_frames(notes: list[dict], frames: int) -> np.ndarray:
    """Bool (T,): judged idle frames (the seams' fades and each span's settling left out)."""
    mask = np.zeros(frames, bool)
    settle = round(SETTLE_S * FPS)
    for s, e in idle_spans(notes):
        mask[max(s + settle, round(MOTION_S * FPS)):min(e, frames)] = True
    return mask


def smoothness(p: np.ndarray, r: int) -> dict[str, float]:
    """Body-joint step at token boundaries / inside tokens, and mean jerk [m/s^3]."""
    body = p[:, :22]
    step = np.linalg.norm(np.diff(body, axis=0), axis=-1).mean(1)  # step[i]: frame i -> i + 1
    boundary = (np.arange(1, len(p)) % r) == 0  # frame i + 1 starts a token
    jerk = np.linalg.norm(np.diff(body, 3, axis=0), axis=-1).mean(1) * FPS ** 3
    return {"boundary_step": float(step[boundary].mean()), "inner_step": float(step[~boundary].mean()),
            "jerk": float(jerk.mean())}


def _distance(actor_p: np.ndarray, reactor_p: np.ndarray) -> np.ndarray:
    return np.linalg.norm(actor_p[:, 0, [0, 2]] - reactor_p[:, 0, [0, 2]], axis=-1)


def evaluate_one(rec: Recording, generated: np.ndarray, reanchors: int, r: int) -> dict[str, Any]:
    """Everything but the false reactions (those need every session's idle threshold)."""
    ska, skr = rec.actor_subject.skeleton(), rec.reactor_subject.skeleton()
    pa = forward_kinematics(rec.actor, ska).positions
    pr = forward_kinematics(rec.reactor, skr).positions
    pg = forward_kinematics(generated, skr).positions
    interactions = []
    for n in rec.segments:
        if n["kind"] != "interaction":
            continue
        s, e = n["start"], n["end"]
        gen = check(n["action"], rec.actor[s:e], generated[s:e], ska, skr)
        real = check(n["action"], rec.actor[s:e], rec.reactor[s:e], ska, skr)
        on_g, on_r = onset(pg, s, e), onset(pr, s, e)
        interactions.append({"action": n["action"], "start": s, "end": e, "passed": bool(gen.passed),
                             "real_passed": bool(real.passed), "figure": round(gen.figure, 4),
                             "real_figure": round(real.figure, 4), "onset_s": None if on_g is None else on_g / FPS,
                             "real_onset_s": None if on_r is None else on_r / FPS})
    dg, dr = _distance(pa, pg), _distance(pa, pr)
    err = dg - dr
    minutes = np.arange(len(err)) / FPS / 60
    minute = round(60 * FPS)
    return {"key": rec.key, "frames": len(rec.actor), "minutes": round(len(rec.actor) / FPS / 60, 3),
            "reanchors": int(reanchors), "interactions": interactions,
            "drift": {"mean_abs_error_m": float(np.abs(err).mean()), "max_abs_error_m": float(np.abs(err).max()),
                      "trend_m_per_min": float(np.polyfit(minutes, err, 1)[0]),
                      "first_minute_error_m": float(np.abs(err[:minute]).mean()),
                      "last_minute_error_m": float(np.abs(err[-minute:]).mean()),
                      "mean_distance_m": float(dg.mean()), "real_mean_distance_m": float(dr.mean())},
            "smooth": {"generated": smoothness(pg, r), "real": smoothness(pr, r)},
            "_motion": {"generated": motion(pg), "real": motion(pr)},
            "_idle": idle_frames(rec.segments, len(rec.actor))}


def summarise(per: list[dict[str, Any]]) -> dict[str, Any]:
    idle = np.concatenate([p["_idle"] for p in per])
    real_h = np.concatenate([p["_motion"]["real"][0] for p in per])[idle]
    real_r = np.concatenate([p["_motion"]["real"][1] for p in per])[idle]
    thr_h, thr_r = float(real_h.max()), float(real_r.max())
    for p in per:
        gh, gr = p["_motion"]["generated"]
        m = p["_idle"]
        flag = ((gh > thr_h) | (gr > thr_r))[m]
        p["false_reactions"] = {"idle_s": round(m.sum() / FPS, 2), "share": float(flag.mean()) if m.any() else 0.0,
                                "hands_share": float((gh[m] > thr_h).mean()) if m.any() else 0.0,
                                "root_share": float((gr[m] > thr_r).mean()) if m.any() else 0.0}
        del p["_motion"], p["_idle"]
    inter = [i for p in per for i in p["interactions"]]
    by_class: dict[str, list[dict]] = defaultdict(list)
    for i in inter:
        by_class[i["action"]].append(i)
    idle_s = sum(p["false_reactions"]["idle_s"] for p in per)
    false_share = sum(p["false_reactions"]["share"] * p["false_reactions"]["idle_s"] for p in per) / max(idle_s, 1e-9)
    delays = [i["onset_s"] - i["real_onset_s"] for i in inter
              if i["onset_s"] is not None and i["real_onset_s"] is not None]
    sm = lambda who, k: float(np.mean([p["smooth"][who][k] for p in per]))  # noqa: E731
    success = float(np.mean([i["passed"] for i in inter]))
    return {
        "sessions": len(per), "minutes": round(sum(p["minutes"] for p in per), 2),
        "interactions": len(inter),
        "success": success, "real_success": float(np.mean([i["real_passed"] for i in inter])),
        "per_class": {c: {"n": len(v), "success": float(np.mean([i["passed"] for i in v])),
                          "real_success": float(np.mean([i["real_passed"] for i in v]))}
                      for c, v in sorted(by_class.items())},
        "false_reactions": {"share": float(false_share), "idle_minutes": round(idle_s / 60, 2),
                            "hands_share": float(sum(p["false_reactions"]["hands_share"] * p["false_reactions"]["idle_s"]
                                                     for p in per) / max(idle_s, 1e-9)),
                            "root_share": float(sum(p["false_reactions"]["root_share"] * p["false_reactions"]["idle_s"]
                                                    for p in per) / max(idle_s, 1e-9)),
                            "threshold_hands_m": thr_h, "threshold_root_m": thr_r,
                            "over_s": MOTION_S, "settle_s": SETTLE_S, "fade_frames": FADE},
        "onset": {"n": len(delays), "missing": sum(i["onset_s"] is None for i in inter),
                  "real_missing": sum(i["real_onset_s"] is None for i in inter),
                  "delay_median_s": float(np.median(delays)) if delays else None,
                  "delay_p90_s": float(np.percentile(delays, 90)) if delays else None,
                  "delay_mean_abs_s": float(np.mean(np.abs(delays))) if delays else None,
                  "moved_m": ONSET_M},
        "drift": {k: float(np.mean([p["drift"][k] for p in per])) for k in per[0]["drift"]}
        | {"worst_trend_m_per_min": float(max((p["drift"]["trend_m_per_min"] for p in per), key=abs))},
        "smooth": {"boundary_over_inner": sm("generated", "boundary_step") / sm("generated", "inner_step"),
                   "real_boundary_over_inner": sm("real", "boundary_step") / sm("real", "inner_step"),
                   "jerk_m_s3": sm("generated", "jerk"), "real_jerk_m_s3": sm("real", "jerk"),
                   "jerk_ratio": sm("generated", "jerk") / sm("real", "jerk")},
        "reanchors": {"total": sum(p["reanchors"] for p in per),
                      "per_minute": sum(p["reanchors"] for p in per) / max(sum(p["minutes"] for p in per), 1e-9)},
        "targets": TARGETS,
    }


def run(model, path: str | Path, limit: int | None = None, seed: int = 0, progress: bool = True,
        save: str | Path | None = None, skip: int = 0, placed: bool = False) -> dict[str, Any]:
    """Stream the model through the sessions of `path` (`limit` of them after the first
    `skip`; session k of the file samples with seed + k); the report. `placed`: each
    stream starts from where the session's reactor stands at its first frame
    (`StreamingReactor(reactor_start=...)`, as a robot knows its own place). With `save`, each
    streamed session is written there as soon as it is done (the real actor beside the
    generated reactor, with segments, subjects, re-anchorings and token size), to look at
    or to `judge`: a run cut short keeps what it finished."""

    keys = session_keys(path)
    chosen = keys[skip:][:limit]
    per = []
    out = h5py.File(save, "w") if save else None
    if out is not None:
        out.attrs.update({"source": "reactor eval sessions (generated reactor)", "real": str(path)})
    try:
        for rec in tqdm(iter_sessions(path, chosen), total=len(chosen), desc="sessions", unit="session",
                        disable=not progress):
            gen, reanchors = stream(model, rec.actor, seed=seed + keys.index(rec.key),
                                    reactor_start=rec.reactor[0] if placed else None)
            per.append(evaluate_one(rec, gen, reanchors, model.r))
            if out is not None:
                d = out.create_dataset(rec.key, data=np.concatenate([rec.actor, gen], -1).astype(np.float32))
                d.attrs.update(attributes(rec.segments, rec.actor_subject, rec.reactor_subject)
                               | {"reanchors": str(reanchors), "token_frames": str(model.r)})
                out.flush()
    finally:
        if out is not None:
            out.close()
    return {"data": str(path), "seed": seed, "placed": placed, "summary": summarise(per), "sessions": per}


def judge(path: str | Path, streamed: list[str | Path]) -> dict[str, Any]:
    """The report for sessions streamed earlier (`run(..., save=...)`, maybe in parts),
    judged together against the real sessions of `path`: one idle threshold over all."""

    real = {r.key: r for r in iter_sessions(path)}
    per = []
    for f in streamed:
        for gen in iter_sessions(f):
            if gen.key not in real:
                raise DataError(f"{f}: session {gen.key!r} is not in {path}")
            with h5py.File(f, "r") as h:
                at = h[gen.key].attrs
                reanchors, r = int(at.get("reanchors", -1)), int(at.get("token_frames", 0))
            if r < 1 or reanchors < 0:
                raise DataError(f"{f}: session {gen.key!r} has no re-anchoring count or token size; "
                                f"write it with `reactor eval sessions --save`")
            if not np.array_equal(gen.actor, real[gen.key].actor):
                raise DataError(f"{f}: session {gen.key!r}'s actor differs from {path}'s")
            per.append(evaluate_one(real[gen.key], gen.reactor, reanchors, r))
    if not per:
        raise DataError(f"no streamed sessions in {', '.join(map(str, streamed))}")
    return {"data": str(path), "streamed": [str(f) for f in streamed], "summary": summarise(per),
            "sessions": per}
