"""The config helpers every command shares (pbrl.configs): plain dicts from a DictConfig, and merging."""

import pytest
from omegaconf import OmegaConf

from pbrl.configs import merged, to_plain


def test_to_plain_resolves_drops_hydra_and_copies():
    cfg = OmegaConf.create({"a": {"b": 2}, "c": "${a.b}", "hydra": {"run": {"dir": "x"}}})
    assert to_plain(cfg) == {"a": {"b": 2}, "c": 2}
    src = {"a": {"b": [1]}}
    out = to_plain(src)
    out["a"]["b"].append(2)
    assert src == {"a": {"b": [1]}}, "a plain mapping must be deep-copied"
    with pytest.raises(TypeError, match="mapping"):
        to_plain([1, 2])


def test_merged_is_omegaconf_merge():
    """Nested mappings merge key by key; lists, None and scalars replace; the inputs are untouched."""
    base = {
        "house": {"preset": "small", "pool": 4},
        "reward_weights": {"mode": "dirichlet", "seed": 3},
        "seeds": [1, 2],
        "max_steps": 500,
    }
    over = {"house": {"pool": None}, "reward_weights": {"mode": "none"}, "seeds": [7], "num_envs": 2}
    assert merged(base, over) == {
        "house": {"preset": "small", "pool": None},
        "reward_weights": {"mode": "none", "seed": 3},
        "seeds": [7],
        "max_steps": 500,
        "num_envs": 2,
    }
    assert base["house"]["pool"] == 4
    assert merged(OmegaConf.create(base), {}) == base
