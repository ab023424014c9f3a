"""How much each K+1 prompt changes a trained policy's actions, on the same observations.

Rolls the policy out under uniform w in a house preset's validation houses (sampled actions), then
re-runs it over exactly those observation sequences (recurrent, from each episode's start) with each
prioritised row's w (objective k at 0.5 / the others at 0.125 for K = 5, the K+1 table's ν = 4), and
prints per row the mean KL(π_row ‖ π_uniform) per step and the share of steps whose most likely
action changes. A row whose column does not respond in the K+1 table but whose KL is large has learnt
to act differently under its prompt, just not in a way that pays in its objective; a row with KL near
zero has not learnt to read that part of w at all (docs/training.md, session 19).

    .venv/bin/python scripts/prompt_sensitivity.py CHECKPOINT [--envs 64] [--steps 150] [--preset small]
"""

from __future__ import annotations

import argparse

import torch
from torchrl.envs.utils import ExplorationType, set_exploration_type
from torchrl.modules import set_recurrent_mode

from pbrl.evaluation.table import prioritized_weights
from pbrl.training.checkpoint import load_policy


def log_probs_under(policy, rollout, weights: list[float]) -> torch.Tensor:
    """The policy's action log-probabilities over ``rollout``'s observations with ``w`` replaced."""
    td = rollout.clone()
    td["reward_weights"] = torch.tensor(weights, dtype=td["reward_weights"].dtype).expand_as(td["reward_weights"])
    with set_recurrent_mode(True), torch.no_grad():
        return policy(td)["logits"].log_softmax(-1)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("checkpoint")
    p.add_argument("--envs", type=int, default=64)
    p.add_argument("--steps", type=int, default=150)
    p.add_argument("--preset", default="small")
    p.add_argument("--seed", type=int, default=0)
    args = p.parse_args()
    torch.manual_seed(args.seed)
    bundle = load_policy(args.checkpoint)
    rows = {name or "uniform": w for name, w in prioritized_weights(bundle.objectives, nu=4.0)}
    env = bundle.make_env(
        num_envs=args.envs,
        max_steps=args.steps,
        reward_weights={"mode": "fixed", "weights": rows["uniform"]},
        house={"preset": args.preset, "split": "val"},
    )
    policy = bundle.actor_critic.get_policy_operator()
    with set_exploration_type(ExplorationType.RANDOM), torch.no_grad():
        rollout = env.rollout(args.steps, policy, break_when_any_done=False)
    env.close()
    base = log_probs_under(policy, rollout, rows["uniform"])
    print(f"{bundle.path}: {rollout.numel()} steps ({args.envs} envs x {args.steps}), {args.preset} validation houses")
    print(f"{'prompt':20s} {'KL(row || uniform)':>19s} {'argmax changed':>15s}")
    for name, w in rows.items():
        lp = log_probs_under(policy, rollout, w)
        kl = (lp.exp() * (lp - base)).sum(-1).mean().item()
        changed = (lp.argmax(-1) != base.argmax(-1)).float().mean().item()
        print(f"{name:20s} {kl:19.4f} {changed:15.3f}")


if __name__ == "__main__":
    main()
