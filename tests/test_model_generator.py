import numpy as np
import torch
from model_util import micro_config, random_model

from marrs.model.aum import AUM
from marrs.model.config import GeneratorConfig
from marrs.model.diffusion import SIGMA_MAX, Schedule, sample
from marrs.model.masking import training_mask

torch.set_num_threads(1)


def tokens(b, length, d=8, seed=0):
    g = torch.Generator().manual_seed(seed)
    return {u: torch.randn(b, length, d, generator=g, dtype=torch.double) for u in ("body", "hands")}


def test_forward_shapes_and_loss():
    m = random_model()
    a, r = tokens(3, 6), tokens(3, 6, seed=1)
    out, loss = m.generator(a, r, None, torch.Generator().manual_seed(0))
    assert out.z["body"].shape == (3, 6, 16) and out.mask.shape == (3, 6)
    assert loss.ndim == 0 and torch.isfinite(loss)
    assert set(out.losses) == {"body", "hands"}


def test_training_masks():
    cfg = GeneratorConfig(prefix_prob=0.5)
    m = training_mask(2000, 15, cfg, torch.Generator().manual_seed(0), torch.device("cpu"))
    assert m.any(1).all()  # every row has something to learn
    prefix = (m.int().diff(dim=1) >= 0).all(1)  # once masked, masked to the end
    assert 0.4 < prefix.float().mean() < 0.75
    mar = m[~prefix]
    assert mar.float().mean() > 0.6  # MAR ratios are >= 0.7 (ceil)


def test_online_generator_is_causal_by_perturbation():
    m = random_model()
    a, r = tokens(1, 8), tokens(1, 8, seed=1)
    mask = torch.zeros(1, 8, dtype=torch.bool)
    mask[0, 5:] = True
    z = m.generator.fuse(a, r, mask)
    for which in ("actor", "reactor"):
        a2 = {u: v.clone() for u, v in a.items()}
        r2 = {u: v.clone() for u, v in r.items()}
        (a2 if which == "actor" else r2)["hands"][0, 4] += 1.0
        z2 = m.generator.fuse(a2, r2, mask)
        for u in ("body", "hands"):
            assert torch.equal(z2[u][0, :4], z[u][0, :4]), (which, u)
            assert not torch.equal(z2[u][0, 4:], z[u][0, 4:])  # AUM carries hands -> body


def test_offline_generator_sees_the_future():
    m = random_model(micro_config(causal=False))
    a, r = tokens(1, 8), tokens(1, 8, seed=1)
    mask = torch.ones(1, 8, dtype=torch.bool)
    z = m.generator.fuse(a, r, mask)
    a["body"][0, 7] += 1.0
    assert not torch.equal(m.generator.fuse(a, r, mask)["body"][0, 0], z["body"][0, 0])


def test_aum_modes_route_information_one_way():
    torch.manual_seed(0)
    b, h = torch.randn(2, 5, 16), torch.randn(2, 5, 16)
    for mode, body_reads_hands, hands_reads_body in [("none", False, False), ("both", True, True),
                                                     ("body_to_hands", False, True),
                                                     ("hands_to_body", True, False)]:
        aum = AUM(16, mode)
        for p in aum.parameters():
            torch.nn.init.normal_(p)
        ob, oh = aum(b, h)
        ob2, oh2 = aum(b, h + 1.0)
        ob3, oh3 = aum(b + 1.0, h)
        assert (not torch.equal(ob, ob2)) == body_reads_hands, mode
        assert (not torch.equal(oh, oh3)) == hands_reads_body, mode


def test_diffusion_schedule_and_samplers():
    s = Schedule(1000)
    ab = s.alphas_cumprod
    assert ab[0] > 0.999 and ab[-1] < 1e-4 and (ab[1:] < ab[:-1]).all()
    ts, ab_ts = s.respaced(25)
    sigma = np.sqrt((1 - ab) / ab)
    # from t = 0 up to the noisiest step within EDM's sigma_max, and no further
    assert len(ts) == 25 and ts[0] == 0 and sigma[ts[-1]] <= SIGMA_MAX < sigma[ts[-1] + 1]
    np.testing.assert_array_equal(ab_ts, ab[ts])
    # A perfect noise predictor for data at 0.5: samples land on 0.5.
    def eps(x, t, k):
        a = torch.as_tensor(ab, dtype=x.dtype)[t][:, None]
        return (x - a.sqrt() * 0.5) / (1 - a).sqrt()
    for method in ("ddpm", "ddim"):
        x = sample(eps, s, (64, 4), method=method, steps=20, temperature=1.0,
                   generator=torch.Generator().manual_seed(0), device=torch.device("cpu"),
                   dtype=torch.double)
        assert torch.allclose(x, torch.full_like(x, 0.5), atol=1e-3), method
    g = lambda: torch.Generator().manual_seed(1)  # noqa: E731
    x1 = sample(eps, s, (2, 4), method="ddim", steps=10, temperature=1.0, generator=g(),
                device=torch.device("cpu"), dtype=torch.double)
    x2 = sample(eps, s, (2, 4), method="ddim", steps=10, temperature=1.0, generator=g(),
                device=torch.device("cpu"), dtype=torch.double)
    assert torch.equal(x1, x2)


def test_head_sampling_matches_the_plain_forward():
    """The batched-modulation sampler computes the same thing as calling forward per step."""
    m = random_model()
    head = m.generator.heads["body"]
    z = torch.randn(3, 16, dtype=torch.double)
    fast = head.sample(z, method="ddpm", steps=7, temperature=1.0, generator=torch.Generator().manual_seed(0))
    slow = sample(lambda x, t, k: head(x, t, z), head.schedule, (3, 8), method="ddpm", steps=7,
                  temperature=1.0, generator=torch.Generator().manual_seed(0),
                  device=torch.device("cpu"), dtype=torch.double)
    torch.testing.assert_close(fast, slow)


def test_grouped_sampling_equals_each_head_alone():
    from marrs.model.diffloss import sample_grouped

    m = random_model()
    heads = [m.generator.heads[u] for u in ("body", "hands")]
    zs = [torch.randn(4, 16, dtype=torch.double) for _ in heads]
    # A perfect (deterministic) sampler makes the comparison independent of noise order.
    grouped = sample_grouped(heads, zs, method="ddim", steps=6, temperature=0.0, generator=None)
    for h, z, out in zip(heads, zs, grouped, strict=True):
        alone = h.sample(z, method="ddim", steps=6, temperature=0.0, generator=None)
        torch.testing.assert_close(out, alone)
