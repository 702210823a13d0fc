"""The ablation variants (paper Tab. 2-5) are real models: they build from their configs,
keep causality, train (the loss falls), save/load, and name what they cannot do."""

import numpy as np
import pytest
import torch
from model_util import micro_config, random_model, random_motion

from marrs.model import MARRS, checkpoint, model_config
from marrs.model.ablations import ConcatFuse, L2Head
from marrs.model.config import ModelConfig
from marrs.model.errors import ConfigError
from marrs.model.sampling import generate
from marrs.model.streaming import StreamingReactor

torch.set_num_threads(1)

VARIANTS = {
    "l2": dict(generator={"head": "l2"}),
    "concat": dict(generator={"fuse": "concat"}),
    "whole": dict(units="whole", generator={"aum": "none"}),
}


def variant(name: str, seed: int = 0) -> MARRS:
    return random_model(micro_config().replace(**VARIANTS[name]), seed=seed)


def test_variants_build_the_swapped_parts():
    assert all(isinstance(h, L2Head) for h in variant("l2").generator.heads.values())
    assert all(isinstance(a, ConcatFuse) for a in variant("concat").generator.acf.values())
    whole = variant("whole")
    assert whole.units == ("whole",) and list(whole.vae.units) == ["whole"]
    # nano-sized variants stay within 10% of the full generator's parameters
    from marrs.model import count_parameters
    full = count_parameters(MARRS(model_config("nano")).generator)
    for name in ("l2", "concat"):
        n = count_parameters(MARRS(model_config("nano").replace(**VARIANTS[name])).generator)
        assert abs(n - full) / full < 0.1, (name, n, full)


@pytest.mark.parametrize("name", sorted(VARIANTS))
def test_variants_are_causal(name):
    m = variant(name)
    actor = random_motion(48, seed=1)
    base = generate(m, actor, "causal", seed=3)
    changed = actor.copy()
    changed[29:] += 0.3
    out = generate(m, changed, "causal", seed=3)
    np.testing.assert_array_equal(out[: 28 - m.r + 2], base[: 28 - m.r + 2])
    assert not np.array_equal(out, base)


@pytest.mark.parametrize("name", sorted(VARIANTS))
def test_variants_learn(name):
    """A few Adam steps on one batch of tokens lower the generator's loss."""
    m = variant(name).float().train()
    g = torch.Generator().manual_seed(0)
    tok = {u: torch.randn(4, 6, 8, generator=g) for u in m.units}
    opt = torch.optim.Adam(m.generator.parameters(), lr=3e-3)
    losses = []
    for _ in range(40):
        _, loss = m.generator(tok, tok, None, torch.Generator().manual_seed(1))
        opt.zero_grad()
        loss.backward()
        opt.step()
        losses.append(loss.item())
    assert np.mean(losses[-5:]) < 0.7 * np.mean(losses[:5]), losses[::8]


def test_l2_head_samples_deterministically():
    m = variant("l2")
    actor = random_motion(24, seed=2)
    np.testing.assert_array_equal(generate(m, actor, "causal", seed=0), generate(m, actor, "causal", seed=9))


def test_whole_unit_streams_like_the_whole_clip():
    m = variant("whole")
    actor = random_motion(40, seed=4)
    whole = generate(m, actor, "causal", seed=7)
    s = StreamingReactor(m, seed=7, reanchor_distance=None)
    streamed = np.concatenate([s.push(actor[k:k + 5]) for k in range(0, 40, 5)])
    np.testing.assert_allclose(streamed, whole, rtol=0, atol=1e-4)


def test_whole_unit_vae_reconstructs_body_and_hands():
    m = variant("whole")
    feats = {"body": torch.randn(2, 24, 153, dtype=torch.float64),
             "hands": torch.randn(2, 24, 180, dtype=torch.float64)}
    out, loss = m.vae(feats, torch.Generator().manual_seed(0))
    assert {k: tuple(v.shape) for k, v in out.recon.items()} == {"body": (2, 24, 153), "hands": (2, 24, 180)}
    assert set(out.mu) == {"whole"} and torch.isfinite(loss)


def test_concat_fuse_refuses_to_stream_with_the_reason():
    with pytest.raises(ConfigError, match="streaming runs ACF only.*fuse='concat'"):
        StreamingReactor(variant("concat")).push(random_motion(4))


def test_bad_ablation_configs_name_field_and_choices():
    with pytest.raises(ConfigError, match="generator.head 'l1' is not one of: diffusion, l2"):
        micro_config(head="l1")
    with pytest.raises(ConfigError, match="units 'whole' has one unit.*aum must be 'none'"):
        micro_config().replace(units="whole")


def test_variants_save_and_load(tmp_path):
    for name in VARIANTS:
        m = variant(name).float()
        checkpoint.save(tmp_path / name, m, {})
        back, _ = checkpoint.load(tmp_path / name)
        assert back.cfg == m.cfg
        actor = random_motion(16, seed=1)
        np.testing.assert_array_equal(generate(back, actor, seed=0), generate(m, actor, seed=0))


def test_configs_written_before_the_ablation_fields_still_load():
    d = ModelConfig().to_dict()
    del d["units"], d["generator"]["head"], d["generator"]["fuse"]
    cfg = ModelConfig.from_dict(d)
    assert (cfg.units, cfg.generator.head, cfg.generator.fuse) == ("body_hands", "diffusion", "acf")
