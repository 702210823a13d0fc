import pytest

from marrs.model import MARRS, ModelConfig, count_parameters, model_config
from marrs.model.config import PAPER_PARAMS, SIZES
from marrs.model.errors import ConfigError


def test_unknown_size_lists_known_ones():
    with pytest.raises(ConfigError, match="sizes are: nano, tiny, small, base"):
        model_config("huge")


@pytest.mark.parametrize("name", ["tiny", "small", "base"])
def test_parameter_counts_match_table_9(name):
    n = count_parameters(MARRS(model_config(name)).generator)
    assert abs(n - PAPER_PARAMS[name]) / PAPER_PARAMS[name] < 0.10, n


def test_base_uses_the_papers_hyperparameters():
    c = model_config("base")
    assert (c.generator.layers, c.generator.width, c.generator.head_depth, c.generator.head_width,
            c.vae.latent, c.vae.width, c.frames_per_token) == (8, 384, 3, 1024, 256, 256, 4)


@pytest.mark.parametrize("name", list(SIZES))
def test_config_round_trips_through_dict(name):
    c = model_config(name)
    assert ModelConfig.from_dict(c.to_dict()) == c


def test_unknown_and_missing_fields_are_named():
    d = model_config("nano").to_dict()
    d["generator"]["colour"] = 1
    with pytest.raises(ConfigError, match="colour"):
        ModelConfig.from_dict(d)
    d = model_config("nano").to_dict()
    del d["vae"]["latent"]
    with pytest.raises(ConfigError, match="latent"):
        ModelConfig.from_dict(d)


def test_bad_choices_name_the_valid_ones():
    with pytest.raises(ConfigError, match="both, none, body_to_hands, hands_to_body"):
        model_config("nano").replace(generator={"aum": "sideways"})
    with pytest.raises(ConfigError, match="ddpm, ddim"):
        model_config("nano").replace(sampling={"method": "euler"})
