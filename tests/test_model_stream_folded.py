"""The streaming forms with rearranged weights (`vae_stream.StackedVAE`, the folded ACF step,
`GroupedSampler`) compute what the plain modules compute, to float64 rounding."""

import numpy as np
import pytest
import torch
from model_util import micro_config, random_model, random_motion

from marrs.model.conv import StreamState
from marrs.model.sampling import generate
from marrs.model.streaming import StreamingReactor, stream_clip
from marrs.model.vae_stream import StackedVAE

torch.set_num_threads(1)


def with_latent_stats(m, seed=0):
    """Non-trivial latent statistics: the stacked VAE folds them into its weights and its
    decoder caches' start value."""
    g = torch.Generator().manual_seed(seed)
    d = m.cfg.vae.latent
    m.set_latent_stats({u: torch.randn(d, generator=g, dtype=torch.double) for u in m.units},
                       {u: 0.5 + torch.rand(d, generator=g, dtype=torch.double) for u in m.units})
    return m


@pytest.mark.parametrize("units", ["body_hands", "whole"])
def test_stacked_vae_chunk_by_chunk_equals_the_whole_clip(units):
    m = with_latent_stats(random_model(micro_config(aum="both" if units == "body_hands" else "none")
                                       .replace(units=units)))
    g = torch.Generator().manual_seed(1)
    feats = {"body": torch.randn(2, 48, 153, generator=g, dtype=torch.double),
             "hands": torch.randn(2, 48, 180, generator=g, dtype=torch.double)}
    whole = m.encode(feats)
    v, state, parts = StackedVAE(m), StreamState(), []
    for a, b in ((0, 4), (4, 12), (12, 16), (16, 48)):  # ragged chunks of whole tokens
        parts.append(v.encode({u: f[:, a:b] for u, f in feats.items()}, state))
    for u in m.units:
        torch.testing.assert_close(torch.cat([p[u] for p in parts], 1), whole[u], rtol=0, atol=1e-10)
    tokens = {u: torch.randn(2, 12, m.cfg.vae.latent, generator=g, dtype=torch.double) for u in m.units}
    whole = m.decode(tokens)
    state, parts = StreamState(), []
    for a, b in ((0, 1), (1, 2), (2, 7), (7, 12)):
        parts.append(v.decode({u: t[:, a:b] for u, t in tokens.items()}, state))
    for u in ("body", "hands"):
        torch.testing.assert_close(torch.cat([p[u] for p in parts], 1), whole[u], rtol=0, atol=1e-10)


@pytest.mark.parametrize("condition", ["same", "past"])
def test_stream_with_latent_stats_equals_whole_clip_causal_sampling(condition):
    m = with_latent_stats(random_model(micro_config(condition=condition)))
    actor = random_motion(60, seed=3)
    whole = generate(m, actor, "causal", seed=2)
    streamed = stream_clip(StreamingReactor(m, seed=2, reanchor_distance=None), actor, chunk=7)
    np.testing.assert_allclose(streamed[: len(whole)], whole, rtol=0, atol=1e-8)


@pytest.mark.parametrize("gen", [{}, {"condition": "past"}, {"aum": "body_to_hands"}, {"causal": False}])
def test_whole_clip_fuse_equals_the_module_fuse(gen):
    """Sampling's stacked, folded fuse (`Generator.whole_clip`) against the modules, for
    MAR masks over the whole clip and for the prefixes causal sampling takes."""
    m = random_model(micro_config(**gen))
    g = torch.Generator().manual_seed(4)
    length, d = 14, m.cfg.generator.token_dim  # longer than the 6-token context
    actor = {u: torch.randn(3, length, d, generator=g, dtype=torch.double) for u in m.units}
    reactor = {u: torch.randn(3, length, d, generator=g, dtype=torch.double) for u in m.units}
    whole = m.generator.whole_clip(actor)
    mask = torch.rand(3, length, generator=g) < 0.5
    ref, got = m.generator.fuse(actor, reactor, mask), whole.fuse(reactor, mask)
    for u in m.units:
        torch.testing.assert_close(got[u], ref[u], rtol=0, atol=1e-10)
    if m.cfg.generator.causal:
        for n in (1, 5, 9):
            ref = m.generator.fuse({u: x[:, :n] for u, x in actor.items()},
                                   {u: x[:, :n] for u, x in reactor.items()}, mask[:, :n])
            got = whole.fuse(reactor, mask[:, :n])
            for u in m.units:
                torch.testing.assert_close(got[u], ref[u], rtol=0, atol=1e-10)
    else:
        with pytest.raises(ValueError, match="non-causal"):
            whole.fuse(reactor, mask[:, :5])


def test_rearranged_weights_follow_every_weight_change():
    """The stacked copies are kept between streams and clips, and rebuilt when any weight
    or latent statistic changes (in place, as an optimiser step does)."""
    m = random_model()
    actor = random_motion(24, seed=1)
    first = generate(m, actor, "causal", seed=0)
    assert np.array_equal(generate(m, actor, "causal", seed=0), first)
    old = StreamingReactor(m, seed=0, reanchor_distance=None)  # holds the weights as they are
    changes = [m.generator.acf["hands"].layers[0].r_mlp[0].weight, m.generator.heads["body"].final.linear.bias,
               m.vae.units["body"].decoder.conv_out.weight, m.latent_std_hands, m.generator.reactor_in["body"].bias]
    for t in changes:
        with torch.no_grad():
            t.mul_(1.5)
        out = generate(m, actor, "causal", seed=0)
        streamed = stream_clip(StreamingReactor(m, seed=0, reanchor_distance=None), actor)
        np.testing.assert_allclose(streamed, out, rtol=0, atol=1e-8)
        assert not np.allclose(out, first), "a changed weight must change the reaction"
        first = out
    # the stream started before the changes keeps the weights it started with
    np.testing.assert_allclose(stream_clip(old, actor), generate(random_model(), actor, "causal", seed=0),
                               rtol=0, atol=1e-8)
