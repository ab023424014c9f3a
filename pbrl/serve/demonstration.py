"""A demonstration driven by a person: each key press is one env step (paper Sec. 3.3, "Human
Demonstrations"). The steps form the same ``[1, T]`` episode TensorDict that ``env.rollout``
returns, which is what the MCAP writer records and the DemonstrationLearner reads."""

from __future__ import annotations

import torch
from tensordict import TensorDictBase
from torchrl.envs.utils import step_mdp

from pbrl.envs.tasks.navigation import ACTIONS
from pbrl.serve.policy_runner import PolicyRunner, Trajectory, trajectory_from_episode


class DemonstrationDrive:
    """The live demonstration: reset to an episode, step with the person's actions, hand out the episode."""

    def __init__(self, runner: PolicyRunner):
        self.runner = runner
        self.steps: list[TensorDictBase] = []
        self.current: TensorDictBase | None = None
        self.episode_seed: int | None = None
        self.done = False

    def reset(self, episode_seed: int) -> dict:
        return self.runner.call(self._reset, int(episode_seed))

    def _reset(self, episode_seed: int) -> dict:
        env = self.runner.env("demonstration")
        env.set_seed(episode_seed)
        self.current = env.reset()
        uniform = torch.full_like(self.current["reward_weights"], 1.0 / self.runner.num_objectives)
        self.current["reward_weights"] = uniform  # a person's demonstration has no w; keep the uniform one
        self.steps, self.episode_seed, self.done = [], episode_seed, False
        return self._view(env)

    def step(self, action: str) -> dict:
        if action not in ACTIONS:
            raise ValueError(f"unknown action {action!r}; actions are {ACTIONS}")
        if self.current is None:
            raise ValueError("no demonstration episode: start one first")
        if self.done:
            raise ValueError("the demonstration episode has ended (Done or the step limit); save it or start a new one")
        return self.runner.call(self._step, ACTIONS.index(action))

    def _step(self, a: int) -> dict:
        env = self.runner.env("demonstration")
        td = self.current.clone()
        td["action"] = torch.full(env.action_spec.shape, a, dtype=torch.int64)
        td = env.step(td)
        self.steps.append(td)
        self.done = bool(td["next", "done"].any())
        self.current = step_mdp(td, exclude_action=True)
        return self._view(env)

    def _view(self, env) -> dict:
        base = env.base_env.env
        path = [s["pose"][0, :2].tolist() for s in self.steps] + [self.current["pose"][0, :2].tolist()]
        totals = (
            torch.stack([s["next", "sub_rewards"][0] for s in self.steps]).sum(0).tolist()
            if self.steps
            else [0.0] * self.runner.num_objectives
        )
        goal = base.target_categories[int(self.current["goal"][0])] if "goal" in self.current.keys() else None
        return {
            "frame": self.current["rgb"][0].numpy(),
            "path": path,
            "steps": len(self.steps),
            "done": self.done,
            "sub_rewards": dict(zip(self.runner.objectives, totals)),
            "goal": goal,
            "house": base.houses[0],
            "episode_seed": self.episode_seed,
            "max_steps": int(base.max_episode_steps),
        }

    def episode(self) -> TensorDictBase:
        """The demonstration as an ``env.rollout``-shaped TensorDict ``[1, T]``."""
        if not self.steps:
            raise ValueError("the demonstration is empty: drive the robot (arrow keys) before saving")
        return torch.stack(self.steps, dim=1)

    def trajectory(self) -> Trajectory:
        ep = self.episode()
        return self.runner.call(
            lambda: trajectory_from_episode(
                ep, self.runner.env("demonstration"), ep[0, 0]["reward_weights"].double().numpy(), self.episode_seed
            )
        )
