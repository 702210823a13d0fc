import numpy as np
import pytest
import torch
from model_util import micro_config, random_model, random_motion

from marrs.model.errors import InputError
from marrs.model.sampling import generate
from marrs.model.streaming import StreamingReactor

torch.set_num_threads(1)


@pytest.fixture(scope="module")
def model():
    return random_model()


def test_streaming_equals_whole_clip_causal_sampling(model):
    """84 frames = 21 tokens, longer than the 6-token context: the window slides."""
    actor = random_motion(84, seed=5)
    whole = generate(model, actor, "causal", seed=7)
    s = StreamingReactor(model, seed=7, reanchor_distance=None)
    sizes = (3, 1, 4, 7, 2, 5)  # ragged chunks, as frames arrive
    out, k, i = [], 0, 0
    while k < 84:
        n = sizes[i % len(sizes)]
        out.append(s.push(actor[k:k + n]))
        k, i = k + n, i + 1
    streamed = np.concatenate(out)
    assert streamed.shape == whole.shape
    np.testing.assert_allclose(streamed, whole, rtol=0, atol=1e-4)


def test_later_actor_frames_change_no_earlier_reactor_frame(model):
    actor = random_motion(64, seed=1)
    base = generate(model, actor, "causal", seed=3)
    r = model.r
    for t in (20, 33, 46):
        changed = actor.copy()
        changed[t + 1:] += 0.3
        out = generate(model, changed, "causal", seed=3)
        np.testing.assert_array_equal(out[: t - r + 2], base[: t - r + 2])
        assert not np.array_equal(out, base)


def test_frames_come_out_one_token_at_a_time(model):
    s = StreamingReactor(model, seed=0)
    actor = random_motion(9)
    assert [len(s.push(f)) for f in actor] == [0, 0, 0, 4, 0, 0, 0, 4, 0]


def test_bad_input_names_field_and_frame(model):
    s = StreamingReactor(model)
    with pytest.raises(InputError, match=r"actor frames.*\(56, 3\)"):
        s.push(np.zeros((4, 55, 3)))
    bad = random_motion(6)
    bad[5, 10, 1] = np.nan
    s.push(bad[:2])
    with pytest.raises(InputError, match="stream frame 5 .* row 10"):
        s.push(bad[2:])
    with pytest.raises(InputError, match="actor: frame 3"):
        generate(model, np.where(np.arange(8)[:, None, None] == 3, np.inf, random_motion(8)))


def test_state_is_bounded_and_reanchoring_keeps_streams_going(model):
    """A 600-frame walk of 6 m: the anchor follows, the state stops growing."""
    actor = random_motion(600, seed=2, walk=0.01)
    s = StreamingReactor(model, seed=1, reanchor_distance=1.0)
    sizes, out = [], []
    for k in range(0, 600, 4):
        out.append(s.push(actor[k:k + 4]))
        sizes.append(s.state_nbytes())
    out = np.concatenate(out)
    assert s.reanchors >= 3 and np.isfinite(out).all()
    assert max(sizes[len(sizes) // 2:]) == sizes[-1]
    assert np.linalg.norm(s.anchor[[0, 2]] - actor[-1, -1, [0, 2]]) < 1.0 + 0.5


def test_an_actor_standing_still_never_reanchors(model):
    """Wherever the (random-weight) reactor wanders, only the actor's drift moves the
    anchor: each re-anchoring rebuilds every cache (15 token steps)."""
    s = StreamingReactor(model, seed=1, reanchor_distance=0.5)
    out = np.concatenate([s.push(f) for f in random_motion(240, seed=2)])
    assert np.linalg.norm(out[:, -1, [0, 2]] - out[:1, -1, [0, 2]], axis=-1).max() > 0.5
    assert s.reanchors == 0


def test_offline_sampling_shapes(model):
    actor = random_motion(30)  # not a whole number of tokens: padded, trimmed
    out = generate(model, actor, "offline", seed=0, iterations=3)
    assert out.shape == (30, 56, 3) and np.isfinite(out).all()
    batch = generate(model, np.stack([actor, actor]), "offline", seed=0)
    assert batch.shape == (2, 30, 56, 3)


def test_a_placed_stream_starts_from_where_the_reactor_stands(model):
    """`reactor_start`: the caches are built from a still past with the reactor there, the
    first frame continues from it (the shipped model's own first tokens then go where
    training had them: docs/results.md), and priming is neither a re-anchoring nor a
    change of cadence; the same seed gives the same stream."""
    actor = random_motion(24, seed=3)
    for k, place in enumerate(([2.5, 0.9, -1.0], [-3.0, 0.9, 2.0], [0.0, 0.9, 4.0])):
        start = random_motion(1, seed=9 + k)[0]
        start[-1] = place
        s = StreamingReactor(model, seed=1, reactor_start=start)
        sizes = [len(s.push(f)) for f in actor[:8]]
        assert sizes == [0, 0, 0, 4, 0, 0, 0, 4] and s.reanchors == 0
        placed = np.concatenate([s.push(actor[:0])] + [s.push(f) for f in actor[8:]])
        again = StreamingReactor(model, seed=1, reactor_start=start)
        np.testing.assert_array_equal(np.concatenate([again.push(f) for f in actor])[8:], placed)
        free = StreamingReactor(model, seed=1).push(actor[:4])
        first = StreamingReactor(model, seed=1, reactor_start=start).push(actor[:4])
        far = [np.linalg.norm(p[0, -1, [0, 2]] - start[-1, [0, 2]]) for p in (first, free)]
        assert far[0] < far[1]


def test_a_bad_reactor_start_is_refused_by_name(model):
    with pytest.raises(InputError, match=r"reactor_start.*\(56, 3\)"):
        StreamingReactor(model, reactor_start=np.zeros((55, 3)))
    with pytest.raises(InputError, match=r"reactor_start: one pose \(56, 3\)"):
        StreamingReactor(model, reactor_start=np.zeros((2, 56, 3)))
    bad = random_motion(1)[0]
    bad[7, 2] = np.nan
    with pytest.raises(InputError, match="reactor_start: frame 0 .* row 7"):
        StreamingReactor(model, reactor_start=bad)
    past = random_model(micro_config(condition="past"))
    with pytest.raises(InputError, match="anticipates"):
        StreamingReactor(past, reactor_start=random_motion(1)[0])
