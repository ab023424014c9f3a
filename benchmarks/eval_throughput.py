"""Episodes/s of a K+1 evaluation table on the grid backend: every env stepped, partial env steps, and
partial env steps with the policy network on the active envs only.

An evaluation batch runs until its longest episode ends (often T, when one episode fails), so most
envs are long finished while the batch still steps. Since session 15 the grid backend computes
visibility and the state observation only for the envs TorchRL's rollout still steps
(``GridNavigationEnv.partial_steps``); since session 31 the episode runner also runs the policy network
on only those envs (``pbrl.evaluation.rollout.on_active_rows``). This times, alternating within one
run, the same table rows (uniform and prioritised w, ``--episodes`` per row in one batch, the policy of
``--checkpoint`` or an untrained one) three ways: every env and the network on the whole batch (the
baseline), partial env steps with the network on the whole batch (a plain callable, which the runner
does not subset), and both partial (the default); checks that all give the same episodes, and prints
episodes/s and the ratios to the baseline (medians over ``--repeats``).

    python benchmarks/eval_throughput.py [--checkpoint PATH] [--episodes 256] [--repeats 3] [--threads 1]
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
    ap.add_argument("--threads", type=int, default=1, help="torch threads (pbrl eval processes=auto: 1 each)")
    a = ap.parse_args()
    torch.set_num_threads(a.threads)  # the runner subsets the network's batch on one thread only
    run, rows = runner(a.checkpoint, a.episodes, a.max_steps)
    whole = EpisodeRunner(
        run.env, lambda td: run.policy(td), run.objectives, deterministic=False, max_steps=a.max_steps
    )
    run.run(rows[0], a.episodes, seed=0)  # warm: houses generated and cached, distance fields built
    variants = {  # name: (partial env steps, runner)
        "all envs, network on all (baseline)": (False, whole),
        "partial env steps, network on all": (True, whole),
        "partial env steps, network on active envs": (True, run),
    }
    rates: dict[str, list[float]] = {k: [] for k in variants}
    results: dict[str, list] = {}
    for _ in range(a.repeats):
        for name, (partial, r) in variants.items():
            GridNavigationEnv.partial_steps = partial
            t0 = time.perf_counter()
            out = [r.run(w, a.episodes, seed=0) for w in rows]
            rates[name].append(len(rows) * a.episodes / (time.perf_counter() - t0))
            results[name] = [[(x.steps, x.sub_rewards) for x in e] for e in out]
    GridNavigationEnv.partial_steps = True
    base_name = next(iter(variants))
    base = statistics.median(rates[base_name])
    print(
        f"{platform.processor() or platform.machine()}, torch {torch.__version__}, {torch.get_num_threads()} threads, "
        f"load {os.getloadavg()[0]:.2f}; {len(rows)} rows x {a.episodes} episodes, T = {a.max_steps}, "
        f"policy {'checkpoint' if a.checkpoint else 'untrained'}"
    )
    print("| variant | episodes/s | × baseline | same episodes as the baseline |\n|---|---|---|---|")
    for name in variants:
        rate = statistics.median(rates[name])
        print(f"| {name} | {rate:.1f} | **{rate / base:.2f}x** | {results[name] == results[base_name]} |")
    if any(results[name] != results[base_name] for name in variants):
        raise SystemExit("a variant changed the episodes")


if __name__ == "__main__":
    main()
