"""A scripted (privileged) agent for the navigation tasks: greedy descent of a distance field.

ObjectNav: turn toward and step along the steepest descent of the goal's geodesic distance field,
call ``Done`` once a goal instance is visible within 1 m. FleeNav: climb the distance-from-start
field; ``Done`` at a local maximum. With ``random_prob`` it takes a random action instead, so that
rollouts vary. Batched over envs; it reads the env's tensors (it is an oracle, not a policy).
"""

from __future__ import annotations

import math

import torch

from pbrl.envs.tasks.fleenav import FleeNavRules
from pbrl.envs.tasks.objectnav import ObjectNavRules
from pbrl.envs.tasks.rules import DONE, MOVE_AHEAD, ROTATE_LEFT, ROTATE_RIGHT, NavigationRules


class GreedyGeodesicAgent:
    """Acts on a task's rules: pass the rules, or an env that holds them (``env.rules``, either backend)."""

    def __init__(self, env, random_prob: float = 0.0, seed: int = 0):
        self.env = env
        self.random_prob = random_prob
        self.gen = torch.Generator().manual_seed(seed)

    @property
    def rules(self) -> NavigationRules:
        return self.env if isinstance(self.env, NavigationRules) else self.env.rules

    def _field(self) -> tuple[torch.Tensor, float]:
        """The field to descend, and its sign (+1 descend, -1 ascend)."""
        rules = self.rules
        if isinstance(rules, ObjectNavRules):
            return rules.goal_field, 1.0
        if isinstance(rules, FleeNavRules):
            return rules.start_field, -1.0
        raise TypeError(f"no scripted agent for {type(rules).__name__}")

    def act(self) -> torch.Tensor:
        env = self.rules
        n = env.num_envs
        field, sign = self._field()
        steps = int(round(360 / env.rotate_deg))
        ang = torch.arange(steps, dtype=torch.float32, device=env.device) * math.radians(env.rotate_deg)
        ahead = env.pos[:, None, :] + torch.stack([torch.cos(ang), torch.sin(ang)], -1)[None] * env.step_size
        vals = env.ht.lookup(field, ahead, float("inf"))
        vals = torch.where(torch.isfinite(vals), vals * sign, torch.full_like(vals, float("inf")))
        here = env.ht.lookup(field, env.pos[:, None], float("inf"))[:, 0] * sign
        best = vals.argmin(-1)
        improves = vals.gather(1, best[:, None])[:, 0] < here - 1e-6
        diff = (best - env.heading_idx) % steps
        turn = torch.where(diff <= steps // 2, torch.full_like(diff, ROTATE_LEFT), torch.full_like(diff, ROTATE_RIGHT))
        turn = torch.where(env.mirrored, ROTATE_LEFT + ROTATE_RIGHT - turn, turn)
        action = torch.where(diff == 0, torch.full_like(diff, MOVE_AHEAD), turn)
        if isinstance(env, ObjectNavRules):
            action = torch.where(env.goal_visible(), torch.full_like(action, DONE), action)
        else:
            action = torch.where(improves, action, torch.full_like(action, DONE))
        rnd = torch.rand(n, generator=self.gen) < self.random_prob
        random_action = torch.randint(0, 3, (n,), generator=self.gen)  # move / turn only
        return torch.where(rnd.to(env.device), random_action.to(env.device), action)
