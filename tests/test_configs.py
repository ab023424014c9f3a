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


def test_a_preset_can_set_per_task_values_that_win_over_the_preset():
    """train.yaml loads experiment_task/<experiment>_<task>.yaml after the experiment when it exists:
    cpu_quick's ObjectNav scales and schedule, FleeNav's own (docs/training.md)."""
    from pbrl.commands.common import load_config
    from pbrl.training.ppo import objective_scales, schedule_factor

    def composed(*overrides):  # the parts read here (run_dir needs a running Hydra job)
        cfg = load_config("train", list(overrides))
        return {k: OmegaConf.to_container(cfg[k], resolve=True) for k in ("algo", "env", "model")}

    on = composed("experiment=cpu_quick")
    fn = composed("experiment=cpu_quick", "task=fleenav")
    plain = composed("task=fleenav")  # no experiment: nothing extra is loaded
    assert on["algo"]["objective_scales"]["house_exploration"] == 9.0
    assert schedule_factor(0, on["algo"]["objective_scale_schedule"]) == pytest.approx(0.067)
    fleenav = ("time_efficiency", "house_exploration", "safety")
    assert objective_scales(fn["algo"]["objective_scales"], fleenav, "cpu").tolist() == [6.75, 3.0, 0.75]
    assert fn["algo"]["objective_scale_schedule"] == []
    # FleeNav's per-objective critic with normalised advantage columns; ObjectNav keeps the scalar one
    assert (fn["model"]["critic"], fn["algo"]["objective_advantage_norm"]) == ("per_objective", True)
    assert (on["model"]["critic"], on["algo"]["objective_advantage_norm"]) == ("scalar", False)
    assert fn["env"]["backend"] == "grid"  # the rest of the preset still applies
    assert plain["algo"]["objective_scales"] is None
