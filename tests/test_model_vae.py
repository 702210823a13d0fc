import pytest
import torch

from marrs.model.config import VAEConfig
from marrs.model.conv import StreamState
from marrs.model.vae import UDVAE, decoder_history_tokens, encoder_history_frames

torch.set_num_threads(1)


def vae(causal=True, depth=2):
    torch.manual_seed(0)
    return UDVAE(VAEConfig(width=16, depth=depth, latent=8, causal=causal)).double().eval()


def test_shapes():
    v = vae()
    feats = {"body": torch.randn(3, 24, 153, dtype=torch.double),
             "hands": torch.randn(3, 24, 180, dtype=torch.double)}
    out, loss = v(feats, torch.Generator().manual_seed(0))
    assert out.mu["body"].shape == (3, 6, 8) and out.recon["hands"].shape == (3, 24, 180)
    assert loss.ndim == 0 and torch.isfinite(loss)
    out, loss = v(feats)
    assert loss is None


@pytest.mark.parametrize("depth", [2, 3])
def test_causal_by_perturbation(depth):
    """Token i depends on frames r*i+r-1 and earlier only, back to the stated history;
    decoded frames of token i depend on tokens <= i only."""
    v = vae(depth=depth)
    x = torch.randn(1, 216, 153, dtype=torch.double)
    mu, _ = v.encode("body", x)
    i = 48
    deps = []
    for f in range(216):
        x2 = x.clone()
        x2[0, f] += 1.0
        if (v.encode("body", x2)[0][0, i] - mu[0, i]).abs().max() > 0:
            deps.append(f)
    assert max(deps) == 4 * i + 3
    assert 4 * i - min(deps) == encoder_history_frames(v.cfg)
    z = torch.randn(1, 56, 8, dtype=torch.double)
    y = v.decode("body", z)
    deps = [j for j in range(56) if (v.decode("body", z + 1.0 * (torch.arange(56) == j)[None, :, None])
                                     - y)[0, 4 * 50:4 * 51].abs().max() > 0]
    assert max(deps) == 50 and 50 - min(deps) == decoder_history_tokens(v.cfg)


def test_non_causal_option_sees_the_future():
    v = vae(causal=False)
    x = torch.randn(1, 40, 153, dtype=torch.double)
    x2 = x.clone()
    x2[0, 20:] += 1.0
    assert (v.encode("body", x2)[0][0, 4] - v.encode("body", x)[0][0, 4]).abs().max() > 0


def test_chunked_equals_whole_sequence():
    v = vae()
    x = torch.randn(2, 64, 180, dtype=torch.double)
    whole, _ = v.encode("hands", x)
    state = StreamState()
    chunks = torch.cat([v.encode("hands", x[:, k:k + 4], state)[0] for k in range(0, 64, 4)], 1)
    torch.testing.assert_close(chunks, whole, rtol=0, atol=1e-12)
    size = state.nbytes()
    v.encode("hands", x[:, :4], state)
    assert state.nbytes() == size  # bounded: one fixed cache per conv
    z = torch.randn(2, 16, 8, dtype=torch.double)
    state = StreamState()
    dec = torch.cat([v.decode("hands", z[:, k:k + 1], state) for k in range(16)], 1)
    torch.testing.assert_close(dec, v.decode("hands", z), rtol=0, atol=1e-12)


def test_linear_path_starts_at_pca_and_reconstructs_its_subspace_exactly():
    """After the PCA start the VAE's posterior mean is the tokens' principal coordinates and
    its decoding the PCA reconstruction: data in a latent-sized subspace comes back exact."""
    v = vae()
    r, d, k = 4, 153, v.cfg.latent
    g = torch.Generator().manual_seed(1)
    q, _ = torch.linalg.qr(torch.randn(r * d, k, generator=g, dtype=torch.double))  # (612, k)
    mean = torch.randn(r * d, generator=g, dtype=torch.double)
    coords = 3.0 * torch.randn(40 * 6, k, generator=g, dtype=torch.double)
    body = (coords @ q.T + mean).reshape(40, 6 * r, d)  # 40 windows of 6 tokens
    hands = torch.randn(40, 6 * r, 180, generator=g, dtype=torch.double)
    v.init_linear_paths({"body": body, "hands": hands})
    out, _ = v({"body": body, "hands": hands})
    assert torch.allclose(out.recon["body"], body, atol=1e-8)
    mu = out.mu["body"].reshape(-1, k)
    tok = body.reshape(-1, r * d)
    centred = tok - tok.mean(0)
    assert torch.allclose(mu @ mu.T, centred @ centred.T, atol=1e-6)  # the coordinates up to a rotation
    # the hands are random (full rank): the best rank-k reconstruction, not better
    err = (out.recon["hands"] - hands).pow(2).sum()
    tok = hands.reshape(-1, r * 180)
    s = torch.linalg.svdvals(tok - tok.mean(0))
    assert torch.isclose(err, s[k:].pow(2).sum(), rtol=1e-6)


def test_linear_path_off_keeps_the_plain_vae():
    torch.manual_seed(0)
    v = UDVAE(VAEConfig(width=16, depth=2, latent=8, linear_path=False))
    assert v.units["body"].encoder.linear is None and v.units["body"].decoder.linear is None
    v.init_linear_paths({"body": torch.randn(2, 8, 153), "hands": torch.randn(2, 8, 180)})  # a no-op


def test_configs_written_before_the_position_loss_and_linear_path_still_load():
    from marrs.model.config import ModelConfig

    d = ModelConfig().to_dict()
    del d["vae"]["pos_weight"], d["vae"]["linear_path"]
    cfg = ModelConfig.from_dict(d)
    assert (cfg.vae.pos_weight, cfg.vae.linear_path) == (0.0, False)
