"""Episodes/s of a K+1 evaluation table on the grid backend, with and without partial steps.

An evaluation batch runs until its longest episode ends (often T, when one episode fails), so most
envs are long finished while the batch still steps. Since session 15 the grid backend computes
visibility and the state observation only for the envs TorchRL's rollout still steps
(``GridNavigationEnv.partial_steps``). This times, alternating within one run, the same table rows
(uniform and prioritised w, ``--episodes`` per row in one batch, the policy of ``--checkpoint`` or
an untrained one) with ``partial_steps`` on and off (the baseline), checks that both give the same
episodes, and prints episodes/s and their ratio (medians over ``--repeats``).

    python benchmarks/eval_throughput.py [--checkpoint PATH] [--episodes 256] [--repeats 3]
"""

from __future__ import annotations

import argparse
import os
import platform
import statistics
import time

import torch

from pbrl.envs.grid_env import GridNavigationEnv
from pbrl.envs.tasks.objectives import OBJECTNAV_OBJECTIVES
from pbrl.evaluation.evaluate import EnvPool, env_overrides, load_checkpoint_policy
from pbrl.evaluation.rollout import EpisodeRunner
from pbrl.evaluation.table import default_nu, prioritized_weights


def runner(checkpoint: str | None, episodes: int, max_steps: int) -> tuple[EpisodeRunner, list]:
    e = {"house": {"preset": "small", "split": "val"}, "max_steps": max_steps, "backend": "grid"}
    if checkpoint:
        bundle = load_checkpoint_policy(checkpoint, "objectnav")
        env = EnvPool(env_overrides(e), num_envs=episodes, episodes=episodes).for_checkpoint(bundle)
        policy, objectives = bundle.actor_critic.get_policy_operator(), bundle.objectives
    else:
        from pbrl.envs.torchrl_env import make_env
        from pbrl.training.env_factory import untrained_policy

        cfg = {"task": "objectnav", "obs_mode": "state", "num_envs": episodes, "reward_weights": {"mode": "none"}, **e}
        objectives = OBJECTNAV_OBJECTIVES
        env, ac = untrained_policy(make_env(cfg), {"visual_encoder": {"name": "state_mlp"}}, len(objectives), seed=0)
        policy = ac.get_policy_operator()
    r = EpisodeRunner(env, policy, objectives, deterministic=False, max_steps=max_steps)
    return r, [w for _, w in prioritized_weights(objectives, default_nu("objectnav"))][:3]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--checkpoint", default=None, help="a cpu_quick ObjectNav checkpoint (default: untrained policy)")
    ap.add_argument("--episodes", type=int, default=256)
    ap.add_argument("--max-steps", type=int, default=150)
    ap.add_argument("--repeats", type=int, default=3)
    a = ap.parse_args()
    run, rows = runner(a.checkpoint, a.episodes, a.max_steps)
    run.run(rows[0], a.episodes, seed=0)  # warm: houses generated and cached, distance fields built
    rates: dict[bool, list[float]] = {True: [], False: []}
    results: dict[bool, list] = {}
    for _ in range(a.repeats):
        for partial in (False, True):
            GridNavigationEnv.partial_steps = partial
            t0 = time.perf_counter()
            out = [run.run(w, a.episodes, seed=0) for w in rows]
            rates[partial].append(len(rows) * a.episodes / (time.perf_counter() - t0))
            results[partial] = [[(x.steps, x.sub_rewards) for x in r] for r in out]
    GridNavigationEnv.partial_steps = True
    same = results[True] == results[False]
    base, new = statistics.median(rates[False]), statistics.median(rates[True])
    print(
        f"{platform.processor() or platform.machine()}, torch {torch.__version__}, {torch.get_num_threads()} threads, "
        f"load {os.getloadavg()[0]:.2f}; {len(rows)} rows x {a.episodes} episodes, T = {a.max_steps}, "
        f"policy {'checkpoint' if a.checkpoint else 'untrained'}"
    )
    print("| all envs (baseline) | partial steps | ratio | same episodes |\n|---|---|---|---|")
    print(f"| {base:.1f} episodes/s | {new:.1f} episodes/s | **{new / base:.2f}x** | {same} |")
    if not same:
        raise SystemExit("partial steps changed the episodes")


if __name__ == "__main__":
    main()
