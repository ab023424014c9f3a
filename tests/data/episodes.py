"""Episode TensorDicts for the MCAP tests: synthetic ones (any K, images, weights) and real rollouts."""

from __future__ import annotations

import torch
from tensordict import TensorDict

OBJECTNAV = ["time_efficiency", "path_efficiency", "house_exploration", "object_exploration", "safety"]
FLEENAV = ["time_efficiency", "house_exploration", "safety"]


def synthetic_episode(
    steps: int,
    k: int = 5,
    *,
    seed: int = 0,
    resolution: int = 16,
    smooth: bool = False,
    weight_change_at: int | None = None,
    terminated: bool = True,
) -> TensorDict:
    """A ``[T]`` episode in the keys of ``env.rollout`` with random values (smooth images for JPEG)."""
    g = torch.Generator().manual_seed(seed)
    if smooth:  # gradients + a soft blob: what JPEG is meant for
        yy, xx = torch.meshgrid(torch.linspace(0, 1, resolution), torch.linspace(0, 1, resolution), indexing="ij")
        phase = torch.rand(steps + 1, 1, 1, 3, generator=g)
        rgb = (127 + 100 * torch.sin(6 * (xx + yy)[None, ..., None] + 6 * phase)).round().to(torch.uint8)
    else:
        rgb = torch.randint(0, 256, (steps + 1, resolution, resolution, 3), dtype=torch.uint8, generator=g)
    pose = torch.rand(steps + 1, 4, generator=g) * torch.tensor([8.0, 6.0, 6.2, 0.0])
    pose[:, 3] = torch.tensor([-30.0, 0.0, 30.0, 60.0])[torch.randint(0, 4, (steps + 1,), generator=g)]
    w = torch.distributions.Dirichlet(torch.ones(k)).sample((2,))
    weights = w[0].expand(steps, k).clone()
    if weight_change_at is not None:
        weights[weight_change_at:] = w[1]
    end = torch.zeros(steps, 1, dtype=torch.bool)
    end[-1] = True
    sub = torch.randn(steps, k, generator=g) * 0.1
    task = torch.zeros(steps, 1)
    task[-1] = 10.0 if terminated else 0.0
    nxt = {
        "rgb": rgb[1:],
        "pose": pose[1:],
        "reward_weights": weights.clone(),
        "sub_rewards": sub,
        "task_reward": task,
        "reward": (weights * sub).sum(-1, keepdim=True) + task,
        "done": end,
        "terminated": end & terminated,
        "truncated": end & (not terminated),
        "success": end.float() * float(terminated),
        "spl": end.float() * 0.75,
        "episode_length": end.float() * steps,
    }
    return TensorDict(
        {
            "rgb": rgb[:-1],
            "pose": pose[:-1],
            "reward_weights": weights,
            "goal": torch.full((steps,), 4),
            "action": torch.randint(0, 6, (steps,), generator=g),
            "logits": torch.randn(steps, 6, generator=g),
            "next": TensorDict(nxt, [steps]),
        },
        [steps],
    )


def real_rollouts(episodes: int = 2, max_steps: int = 10, resolution: int = 32):
    """Episodes of an untrained actor-critic (sampled actions) on the small ObjectNav preset, with their houses."""
    from torchrl.envs import InitTracker
    from torchrl.envs.utils import ExplorationType, set_exploration_type

    from pbrl.envs.torchrl_env import make_env
    from pbrl.evaluation.rollout import navigation_env
    from pbrl.modules.actor_critic import make_actor_critic

    torch.manual_seed(0)
    env = make_env(
        {
            "task": "objectnav",
            "resolution": resolution,
            "max_steps": max_steps,
            "seed": 3,
            "house": {"preset": "small"},
            "reward_weights": {"mode": "dirichlet", "seed": 1},
        }
    )
    ac = make_actor_critic(None, env.observation_spec, env.action_spec).eval()
    env.append_transform(InitTracker())
    env.append_transform(ac.recurrent_state_primer())
    nav = navigation_env(env)
    out = []
    with torch.no_grad(), set_exploration_type(ExplorationType.RANDOM):
        for _ in range(episodes):
            td = env.rollout(max_steps + 1, ac.get_policy_operator(), break_when_any_done=True)[0]
            out.append((td, nav.houses[0], list(nav.target_categories)))
    env.close()
    return out
