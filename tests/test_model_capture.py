"""The captured token step (`marrs.model.capture`): a stream through the frozen graph gives
the frames the eager step gives and whole-clip causal sampling gives, for every variant a
stream runs, and falls back to the eager step (with a warning) where it cannot be built."""

import copy
import pickle
from pathlib import Path

import numpy as np
import pytest
import torch
from model_util import micro_config, random_model, random_motion

import marrs.model.capture as capture
from marrs.model import checkpoint
from marrs.model.sampling import generate
from marrs.model.streaming import StreamingReactor, stream_clip

torch.set_num_threads(1)
SHIPPED = Path(__file__).resolve().parents[1] / "marrs" / "weights" / "nano"


def counted(s: StreamingReactor) -> list[int]:
    """Count the stream's captured steps (graph runs)."""
    n, graph = [0], s.captured.graph

    def run(*a):
        n[0] += 1
        return graph(*a)

    s.captured.graph = run
    return n


VARIANTS = {
    "ddpm": {},
    "ddim": {"sampling": {"method": "ddim"}},
    "anticipation": {"gen": {"condition": "past"}},
    "no blend": {"sampling": {"blend": False}},
    "one-way aum": {"gen": {"aum": "hands_to_body"}},
    "one unit": {"gen": {"aum": "none"}, "units": "whole"},
    "l2 head": {"gen": {"head": "l2"}},
}


@pytest.mark.parametrize("name", list(VARIANTS))
def test_captured_stream_equals_eager_stream_and_whole_clip(name):
    v = VARIANTS[name]
    cfg = micro_config(**v.get("gen", {}))
    if "units" in v:
        cfg = cfg.replace(units=v["units"])
    m = random_model(cfg)
    over = v.get("sampling", {})
    actor = random_motion(84, seed=5)  # 21 tokens: past the 6-token context
    s = StreamingReactor(m, seed=7, reanchor_distance=None, **over)
    assert s.captured is not None
    runs = counted(s)
    captured = stream_clip(s, actor, chunk=5)
    eager = stream_clip(StreamingReactor(m, seed=7, reanchor_distance=None, capture=False, **over), actor)
    whole = generate(m, actor, "causal", seed=7, **over)
    assert runs[0] == 21 - 1  # every actor token after the first ran the graph
    np.testing.assert_allclose(captured, eager, rtol=0, atol=1e-10)
    np.testing.assert_allclose(captured, whole, rtol=0, atol=1e-8)


def test_captured_stream_is_deterministic_under_its_seed():
    m = random_model()
    actor = random_motion(40, seed=1)
    a = stream_clip(StreamingReactor(m, seed=3), actor)
    b = stream_clip(StreamingReactor(m, seed=3), actor)
    c = stream_clip(StreamingReactor(m, seed=4), actor)
    np.testing.assert_array_equal(a, b)
    assert not np.allclose(a, c)


def test_captured_stream_through_reanchoring_equals_the_eager_one():
    m = random_model()
    actor = random_motion(300, seed=2, walk=0.01)
    s = StreamingReactor(m, seed=1, reanchor_distance=1.0)
    runs = counted(s)
    captured = stream_clip(s, actor, chunk=4)
    e = StreamingReactor(m, seed=1, reanchor_distance=1.0, capture=False)
    eager = stream_clip(e, actor, chunk=4)
    assert s.reanchors == e.reanchors >= 1 and runs[0] >= 70 - 2
    np.testing.assert_allclose(captured, eager, rtol=0, atol=1e-10)


def test_new_weights_get_a_new_graph():
    """The graph holds the weights as constants: a stream after a weight change must not
    run the old one."""
    m = random_model()
    actor = random_motion(24, seed=4)
    before = stream_clip(StreamingReactor(m, seed=0), actor)
    with torch.no_grad():
        for p in m.generator.heads.parameters():
            p.mul_(1.5)
    after = stream_clip(StreamingReactor(m, seed=0), actor)
    eager = stream_clip(StreamingReactor(m, seed=0, capture=False), actor)
    np.testing.assert_allclose(after, eager, rtol=0, atol=1e-10)
    assert not np.allclose(before, after)


@pytest.mark.parametrize("fault", ["no_jit", "trace_fails", "disagrees"])
def test_without_a_capture_the_stream_runs_eagerly_and_says_so(fault, monkeypatch):
    m = random_model(seed=1)
    if fault == "no_jit":
        monkeypatch.delattr(torch.jit, "freeze")
    elif fault == "trace_fails":
        def refuse(*a, **k):
            raise RuntimeError("tracer refused an op")
        monkeypatch.setattr(torch.jit, "trace", refuse)
    else:  # a graph that computes something else must be caught by the check
        real = torch.jit.freeze

        def wrong(mod):
            frozen = real(mod)
            return lambda *a: tuple(t + 1.0 for t in frozen(*a))
        monkeypatch.setattr(torch.jit, "freeze", wrong)
    with pytest.warns(capture.CaptureWarning, match="streaming runs eagerly"):
        s = StreamingReactor(m, seed=2, reanchor_distance=None)
    assert s.captured is None
    actor = random_motion(40, seed=3)
    np.testing.assert_allclose(stream_clip(s, actor), generate(m, actor, "causal", seed=2), rtol=0, atol=1e-8)


def test_shipped_nano_captured_stream_equals_the_eager_one_in_float32():
    m = checkpoint.load(SHIPPED)[0]
    actor = random_motion(120, seed=6)
    s = StreamingReactor(m, seed=7, reanchor_distance=None)
    runs = counted(s)
    captured = stream_clip(s, actor)
    eager = stream_clip(StreamingReactor(m, seed=7, reanchor_distance=None, capture=False), actor)
    assert runs[0] == 120 // 4 - 1
    np.testing.assert_allclose(captured, eager, rtol=0, atol=1e-5)


@pytest.mark.parametrize("gen", [{}, {"condition": "past"}, {"causal": False}, {"fuse": "concat"}, {"head": "l2"}])
def test_captured_offline_sampling_equals_the_eager_one(gen):
    m = random_model(micro_config(**gen))
    actor = np.stack([random_motion(36, seed=1), random_motion(36, seed=2)])  # batch 2, 9 tokens
    eager = generate(m, actor, "offline", seed=5)
    captured = generate(m, actor, "offline", seed=5, capture=True)
    graphs = m._weights_cache[next(k for k in m._weights_cache if k[0] == "captured_offline")][1]
    assert list(graphs) == [(2, 36)] and isinstance(graphs[(2, 36)], capture.CapturedOffline)
    np.testing.assert_allclose(captured, eager, rtol=0, atol=1e-10)
    # another seed: new draws through the same graph (the reveal order is an input)
    np.testing.assert_allclose(generate(m, actor, "offline", seed=6, capture=True),
                               generate(m, actor, "offline", seed=6), rtol=0, atol=1e-10)
    # another shape: a graph of its own
    np.testing.assert_allclose(generate(m, actor[0, :20], "offline", seed=5, capture=True),
                               generate(m, actor[0, :20], "offline", seed=5), rtol=0, atol=1e-10)
    assert len(graphs) == 2


def test_offline_capture_falls_back_with_a_warning(monkeypatch):
    m = random_model(seed=2)
    actor = random_motion(24, seed=3)

    def refuse(*a, **k):
        raise RuntimeError("tracer refused an op")
    monkeypatch.setattr(torch.jit, "trace", refuse)
    with pytest.warns(capture.CaptureWarning, match="offline sampling not captured .*tracer refused"):
        out = generate(m, actor, "offline", seed=1, capture=True)
    np.testing.assert_array_equal(out, generate(m, actor, "offline", seed=1))


@pytest.mark.parametrize("dtype", [torch.float32, torch.float64])
def test_model_pose_conversions_equal_the_data_features(dtype):
    """Streams, whole clips and the captured step convert poses with the torch twins; they
    give what marrs.data.features (numpy, what the data were made with) gives."""
    from marrs.data.features import from_features, to_features

    m = random_model(dtype=dtype)
    g = torch.Generator().manual_seed(0)
    for u in ("body", "hands"):  # non-trivial feature statistics
        getattr(m, f"feat_mean_{u}").copy_(torch.randn(getattr(m, f"feat_mean_{u}").shape, generator=g))
        getattr(m, f"feat_std_{u}").copy_(0.5 + torch.rand(getattr(m, f"feat_std_{u}").shape, generator=g))
    pose = np.stack([random_motion(12, seed=1), random_motion(12, seed=2, walk=0.05)])
    pose[0, 3, 7] = [np.pi, 0, 0]  # a half turn
    anchor = pose[:, 0, -1].astype(np.float64) + 0.3
    ref = to_features(pose, anchor)
    got = m.pose_features(pose, anchor)
    for u in ("body", "hands"):
        mean, std = (getattr(m, f"feat_{k}_{u}").numpy() for k in ("mean", "std"))
        np.testing.assert_allclose(got[u], ((getattr(ref, u) - mean) / std).astype(np.float32), rtol=0, atol=1e-5)
    feats = {u: torch.randn(2, 12, d, generator=g, dtype=dtype) for u, d in (("body", 153), ("hands", 180))}
    want = from_features(*((feats[u].double() * getattr(m, f"feat_std_{u}").double()
                            + getattr(m, f"feat_mean_{u}").double()).numpy() for u in ("body", "hands")), anchor)
    np.testing.assert_allclose(m.features_to_pose(feats, anchor), want, rtol=0, atol=1e-5)


def test_a_model_with_a_captured_graph_pickles_and_copies_and_the_copy_streams_the_same():
    """The model worker gets its model by pickling (spawn): a model that has streamed (so
    carries its captured graph and rearranged weights) must pickle, and the copy rebuilds
    its own graph and gives the same frames."""
    m = random_model(micro_config())
    actor = random_motion(40, seed=2)
    before = stream_clip(StreamingReactor(m, seed=3, reanchor_distance=None), actor)
    assert m.__dict__.get("_weights_cache") or any(
        mod.__dict__.get("_weights_cache") for mod in m.modules())
    for twin in (pickle.loads(pickle.dumps(m)), copy.deepcopy(m)):
        assert not any(mod.__dict__.get("_weights_cache") for mod in twin.modules())
        s = StreamingReactor(twin, seed=3, reanchor_distance=None)
        assert s.captured is not None
        np.testing.assert_allclose(stream_clip(s, actor), before, rtol=0, atol=1e-10)
