"""The TorchRL adapter: specs, the reward-weight transform on the real tasks, partial resets."""

import pytest
import torch
from torchrl.envs.utils import check_env_specs

from pbrl.envs.torchrl_env import make_env


@pytest.mark.parametrize("task,k", [("objectnav", 5), ("fleenav", 3)])
def test_check_env_specs_with_transform(task, k):
    env = make_env(
        {
            "task": task,
            "obs_mode": "rgb+state",
            "house": {"preset": "small"},
            "seed": 0,
            "reward_weights": {"mode": "dirichlet", "seed": 1},
        }
    )
    check_env_specs(env)
    td = env.rollout(12, break_when_any_done=False)
    w = td["reward_weights"]
    assert w.shape == (1, 12, k) if w.ndim == 3 else w.shape[-1] == k
    sub = td["next", "sub_rewards"]
    expected = (td["next", "reward_weights"] * sub).sum(-1, keepdim=True) + td["next", "task_reward"]
    assert torch.allclose(td["next", "reward"], expected, atol=1e-6)
    done = td["next", "done"].reshape(-1)
    if not done.any():  # w stays the same within an episode
        assert torch.allclose(w.reshape(-1, k), w.reshape(-1, k)[:1].expand(-1, k))
    env.close()


def test_unknown_config_key():
    with pytest.raises(ValueError, match=r"unknown env config key\(s\) \['colour'\]"):
        make_env({"task": "objectnav", "colour": "red"})
    with pytest.raises(ValueError, match="unknown task 'flee'"):
        make_env({"task": "flee"})
    # the key sets come from the schema (pbrl/configs/schema.py) that pbrl train composes against
    with pytest.raises(ValueError, match=r"unknown house config key\(s\) \['rooms'\]"):
        make_env({"task": "objectnav", "backend": "grid", "house": {"preset": "small", "rooms": 3}})
    with pytest.raises(ValueError, match=r"unknown reward_weights config key\(s\) \['nu'\]"):
        make_env({"task": "objectnav", "backend": "grid", "reward_weights": {"mode": "dirichlet", "nu": 4}})
    with pytest.raises(ValueError, match=r"unknown objectives config key\(s\) \['safety_treshold'\]"):
        make_env({"task": "objectnav", "backend": "grid", "objectives": {"safety_treshold": 40}})
    # null entries are the env's defaults (as a composed config carries them)
    env = make_env(
        {
            "task": "objectnav",
            "backend": "grid",
            "num_envs": 2,
            "resolution": None,
            "house": {"preset": "small", "pool": None, "seeds": None},
        }
    )
    assert env.batch_size == torch.Size([2])
    env.close()


def test_parallel_env_workers_pass_specs_and_draw_their_own_weights():
    """CPU vectorisation: one ManiSkill env per TorchRL ParallelEnv worker process."""
    import functools

    from torchrl.envs import ParallelEnv
    from torchrl.envs.utils import check_env_specs

    from pbrl.training.env_factory import make_policy_env

    cfg = {"task": "fleenav", "obs_mode": "state", "resolution": 32, "max_steps": 20, "house": {"preset": "small"}}
    env = ParallelEnv(2, functools.partial(make_policy_env, cfg), mp_start_method="spawn")
    try:
        env.set_seed(0)
        check_env_specs(env)
        td = env.rollout(8, break_when_any_done=False)
        assert td.batch_size == (2, 1, 8)
        w = td["reward_weights"][:, 0, 0]
        assert not torch.allclose(w[0], w[1])  # each worker draws its own w
        assert torch.allclose(w.sum(-1), torch.ones(2))
    finally:
        env.close()
