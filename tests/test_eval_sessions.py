"""The session benchmark's figures: the real reactor judged as if generated scores what
Real does (no false reactions, no delay, no drift), and each fault it is meant to catch
(a hand raised while the actor idles, a root wandering off, steps at token boundaries,
a reaction that comes late) moves its own figure by what was put in."""

from __future__ import annotations

import numpy as np
import pytest

from marrs.eval import sessions as bench
from marrs.synth.actions import action
from marrs.synth.session import generate_session, idle_spans
from marrs.synth.sessions import Recording
from marrs.synth.stage import Subject

FPS = 30
R = 4


@pytest.fixture(scope="module")
def rec():
    rng = np.random.default_rng([7, 11])
    a, r = Subject.sample(1, rng), Subject.sample(2, rng)
    acts = (action("give"), action("kick"))
    A, Rr, notes = generate_session(a, r, np.random.default_rng([7, 12, 0]), actions=acts,
                                    aborts=(1, 1), seconds=(60.0, 90.0))
    return Recording("session0000P001Q002", A, Rr, notes, a, r)


def _judge(rec, generated, reanchors=0):
    return bench.summarise([bench.evaluate_one(rec, generated, reanchors, R)])


def test_the_real_reactor_scores_as_real(rec):
    s = _judge(rec, rec.reactor)
    assert s["success"] == s["real_success"] == 1.0
    assert s["false_reactions"]["share"] == 0.0 and s["false_reactions"]["idle_minutes"] > 0.2
    assert s["onset"]["delay_median_s"] == 0.0 and s["onset"]["missing"] == s["onset"]["real_missing"] == 0
    assert s["drift"]["mean_abs_error_m"] == 0.0 and s["drift"]["trend_m_per_min"] == 0.0
    assert s["smooth"]["jerk_ratio"] == pytest.approx(1.0)
    assert s["smooth"]["boundary_over_inner"] == pytest.approx(s["smooth"]["real_boundary_over_inner"])
    assert 0.8 < s["smooth"]["real_boundary_over_inner"] < 1.25


def test_a_hand_raised_while_the_actor_idles_is_a_false_reaction(rec):
    spans = idle_spans(rec.segments)
    s, e = max(spans, key=lambda x: x[1] - x[0])
    gen = rec.reactor.copy()
    # Raise the right arm (shoulder row 17) over one second in the middle of the span.
    mid = (s + e) // 2
    t = np.clip((np.arange(len(gen)) - mid) / FPS, 0, 1)
    gen[:, 17, 2] += (1.2 * np.sin(np.pi * t) ** 2).astype(np.float32)
    res = _judge(rec, gen)
    fr = res["false_reactions"]
    judged = fr["idle_minutes"] * 60 * FPS
    # About the raising second's frames (the lowering's end and the rising's start move
    # less than real idle motion does), all through the hands.
    assert 0.4 * FPS / judged < fr["share"] < 1.6 * FPS / judged
    assert fr["hands_share"] == fr["share"] and fr["root_share"] == 0.0


def test_a_root_that_wanders_off_is_drift(rec):
    gen = rec.reactor.copy()
    minutes = np.arange(len(gen)) / FPS / 60
    gen[:, -1, 0] += (0.3 * minutes).astype(np.float32)  # 0.3 m/min sideways
    d = _judge(rec, gen)["drift"]
    assert d["mean_abs_error_m"] > 0.0 and d["last_minute_error_m"] > d["first_minute_error_m"]
    assert abs(d["trend_m_per_min"]) > 0.05


def test_steps_at_token_boundaries_and_late_reactions_are_seen(rec):
    gen = rec.reactor.copy()
    # A 2 cm jump of the whole body at every token boundary, back within the token.
    k = np.arange(len(gen)) % R
    gen[:, -1, 1] += np.where(k == 0, 0.02, 0.0).astype(np.float32)
    sm = _judge(rec, gen)["smooth"]
    assert sm["boundary_over_inner"] > 1.5 * sm["real_boundary_over_inner"] and sm["jerk_ratio"] > 2
    late = np.concatenate([np.repeat(rec.reactor[:1], 9, 0), rec.reactor[:-9]])  # 0.3 s behind
    on = _judge(rec, late)["onset"]
    assert on["delay_median_s"] == pytest.approx(0.3, abs=0.04)


def test_reanchorings_are_counted_per_minute(rec):
    s = _judge(rec, rec.reactor, reanchors=3)
    assert s["reanchors"]["total"] == 3
    assert s["reanchors"]["per_minute"] == pytest.approx(3 / (len(rec.actor) / FPS / 60), rel=1e-2)
