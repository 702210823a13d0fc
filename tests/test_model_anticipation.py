"""Anticipation (`generator.condition = "past"`): reactor token t sees actor tokens < t, so
the stream has every reactor frame out when the actor frame of the same index arrives."""

import numpy as np
import pytest
import torch
from model_util import micro_config, random_model, random_motion

from marrs.model.config import ConfigError, ModelConfig
from marrs.model.sampling import generate
from marrs.model.streaming import StreamingReactor

torch.set_num_threads(1)


@pytest.fixture(scope="module")
def model():
    return random_model(micro_config(condition="past"))


def test_reactor_token_t_depends_on_actor_tokens_before_t_only(model):
    """Changing actor frames from token t on leaves reactor tokens <= t as they were
    (the same-time model changes token t too: test_model_streaming)."""
    actor = random_motion(64, seed=1)
    base = generate(model, actor, "causal", seed=3)
    r = model.r
    for t in (4, 8, 11):
        changed = actor.copy()
        changed[t * r:] += 0.3
        out = generate(model, changed, "causal", seed=3)
        np.testing.assert_array_equal(out[: (t + 1) * r], base[: (t + 1) * r])
        assert not np.array_equal(out[(t + 1) * r:], base[(t + 1) * r:])


def test_streaming_equals_whole_clip_and_runs_one_token_ahead(model):
    actor = random_motion(84, seed=5)
    whole = generate(model, actor, "causal", seed=7)
    s = StreamingReactor(model, seed=7, reanchor_distance=None)
    assert s.lag_frames == 0
    out, k, i, sizes = [], 0, 0, (3, 1, 4, 7, 2, 5)
    while k < 84:
        n = sizes[i % len(sizes)]
        out.append(s.push(actor[k:k + n]))
        k, i = k + n, i + 1
        assert s.frames_out >= k  # reactor frame k - 1 is out once actor frame k - 1 is in
    streamed = np.concatenate(out)
    assert streamed.shape == (84 + model.r, 56, 3)
    np.testing.assert_allclose(streamed[:84], whole, rtol=0, atol=1e-4)


def test_frames_come_out_with_the_first_actor_frame(model):
    s = StreamingReactor(model, seed=0)
    assert [len(s.push(f)) for f in random_motion(9)] == [4, 0, 0, 4, 0, 0, 0, 4, 0]


def test_reanchoring_keeps_an_anticipating_stream_going(model):
    actor = random_motion(600, seed=2, walk=0.01)
    s = StreamingReactor(model, seed=1, reanchor_distance=1.0)
    out, sizes = [], []
    for k in range(0, 600, 4):
        out.append(s.push(actor[k:k + 4]))
        sizes.append(s.state_nbytes())
    out = np.concatenate(out)
    assert s.reanchors >= 3 and np.isfinite(out).all() and len(out) == 604
    assert max(sizes[len(sizes) // 2:]) == sizes[-1]
    assert np.linalg.norm(s.anchor[[0, 2]] - actor[-1, -1, [0, 2]]) < 1.0 + 0.5


def test_same_time_model_keeps_its_lag_and_old_configs_load_as_same():
    s = StreamingReactor(random_model())
    assert s.lag_frames == s.r - 1
    d = micro_config().to_dict()
    del d["generator"]["condition"]
    assert ModelConfig.from_dict(d).generator.condition == "same"


def test_bad_condition_is_refused_with_the_choices():
    with pytest.raises(ConfigError, match="condition 'later' is not one of: same, past"):
        micro_config(condition="later")
    with pytest.raises(ConfigError, match="needs generator.causal = true"):
        micro_config(condition="past", causal=False)
