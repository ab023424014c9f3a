"""Env steps/s, two parts, each against a baseline measured in the same run:

1. the SAPIEN env for both tasks at 64x64 and 224x224, beside raw SAPIEN camera render + readback of
   the same scene (goal: the env costs at most 1.3x the raw render);
2. the render-free grid backend at N = 1, 64, 256 envs in one process, beside the SAPIEN env with the
   state observation (``obs_mode=state``, small houses; goal: >= 30x its steps/s at N = 256).

    .venv/bin/python benchmarks/env_throughput.py [--steps 300] [--house-seed 3] [--grid-seconds 10]
"""

from __future__ import annotations

import argparse
import os
import platform
import time

os.environ.setdefault("MS_RENDERER_LOG_LEVEL", "error")

import gymnasium as gym  # noqa: E402
import numpy as np  # noqa: E402
import torch  # noqa: E402

import pbrl.envs  # noqa: E402,F401
from pbrl.envs.houses import generate_house  # noqa: E402


def raw_render_rate(env, steps: int) -> float:
    """Move the camera mount and render + read back Color and PositionSegmentation, nothing else."""
    rc = env._sapien_render_camera()
    rng = np.random.default_rng(0)
    t0 = time.perf_counter()
    for _ in range(steps):
        env.heading_idx[:] = int(rng.integers(12))
        env._update_mount()
        env.scene.update_render(update_sensors=True, update_human_render_cameras=False)
        rc.take_picture()
        rc.get_picture("Color")
        rc.get_picture("PositionSegmentation")
    return steps / (time.perf_counter() - t0)


def env_rate(env, steps: int) -> float:
    rng = np.random.default_rng(0)
    actions = rng.choice([0, 0, 0, 1, 2, 4, 5], size=steps)
    env.reset(seed=0, options={"house_seed": env.houses[0].seed})
    t0 = time.perf_counter()
    for a in actions:
        _, _, term, trunc, _ = env.step(int(a))
        if term.any() or trunc.any():
            env.reset(options={})
    return steps / (time.perf_counter() - t0)


def sapien_state_rate(task: str, steps: int) -> float:
    """The SAPIEN env as training used it before the grid backend: state observation, small houses."""
    from pbrl.envs.torchrl_env import make_env

    env = make_env(
        {
            "task": task,
            "obs_mode": "state",
            "resolution": 32,
            "max_steps": 150,
            "house": {"preset": "small", "change_every": 20},
            "reward_weights": {"mode": "none"},
            "seed": 0,
        }
    )
    return _torchrl_rate(env, 1, steps)


def grid_rate(task: str, n: int, seconds: float, warmup: float = 0.0, pool: int = 200) -> float:
    """Grid backend steps/s over ``seconds``; ``warmup`` seconds of steps first, so that the pool's houses
    and their distance fields are mostly cached (training's steady state) rather than generated in the
    timed window."""
    from pbrl.envs.torchrl_env import make_env

    env = make_env(
        {
            "task": task,
            "backend": "grid",
            "obs_mode": "state",
            "num_envs": n,
            "max_steps": 150,
            "house": {"preset": "small", "change_every": 4, "pool": pool},
            "reward_weights": {"mode": "none"},
            "seed": 0,
        }
    )
    return _torchrl_rate(env, n, None, seconds, warmup)


def _torchrl_rate(env, n: int, steps: int | None, seconds: float | None = None, warmup: float = 0.0) -> float:
    """Random moves/turns/looks through TorchRL's step_and_maybe_reset; the first reset, 20 steps and
    ``warmup`` seconds more are excluded."""
    g = torch.Generator().manual_seed(0)
    actions = torch.tensor([0, 0, 0, 1, 2, 4, 5])
    td = env.reset()
    t_warm, k = time.perf_counter(), 0
    while k < 20 or time.perf_counter() - t_warm < warmup:
        td["action"] = actions[torch.randint(0, 7, (n,), generator=g)].reshape(env.batch_size)
        _, td = env.step_and_maybe_reset(td)
        k += 1
    t0, k = time.perf_counter(), 0
    while (steps is not None and k < steps) or (seconds is not None and time.perf_counter() - t0 < seconds):
        td["action"] = actions[torch.randint(0, 7, (n,), generator=g)].reshape(env.batch_size)
        _, td = env.step_and_maybe_reset(td)
        k += 1
    rate = k * n / (time.perf_counter() - t0)
    env.close()
    return rate


def grid_section(steps: int, seconds: float, warmup: float, pool: int) -> None:
    """The SAPIEN state env runs in one house (no house change within its steps); the grid rows come
    cold (houses generated as the pool is first met, inside the timed window) and warm (after
    ``warmup`` seconds of steps), the like-for-like comparison and training's steady state."""
    print(f"grid house pool {pool}, change every 4 episodes; warm = after {warmup:.0f} s of steps")
    print(f"\n{'task':10} {'backend':>8} {'N':>4} {'cache':>6} {'steps/s':>9} {'x SAPIEN state':>15}")
    for task in ("objectnav", "fleenav"):
        base = sapien_state_rate(task, steps)
        print(f"{task:10} {'sapien':>8} {1:>4} {'-':>6} {base:>9.0f} {1.0:>14.2f}x")
        for n in (1, 64, 256):
            for label, w in (("cold", 0.0), ("warm", warmup)):
                rate = grid_rate(task, n, seconds, w, pool)
                print(f"{task:10} {'grid':>8} {n:>4} {label:>6} {rate:>9.0f} {rate / base:>14.1f}x", flush=True)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--steps", type=int, default=300)
    ap.add_argument("--house-seed", type=int, default=3)
    ap.add_argument("--grid-seconds", type=float, default=10.0)
    ap.add_argument("--grid-pool", type=int, default=200, help="grid house pool (cpu_quick's: 200)")
    ap.add_argument("--grid-warmup", type=float, default=20.0, help="seconds of grid steps before the warm rows")
    ap.add_argument("--only", choices=("sapien", "grid"), default=None)
    ap.add_argument("--pairs", type=int, default=1, help="alternating raw/env measurements (median ratio)")
    args = ap.parse_args()
    torch.set_num_threads(1)
    house = generate_house(args.house_seed, "procthor")
    print(
        f"machine: {platform.node()} · {os.cpu_count()} CPUs · {platform.processor() or platform.machine()} · "
        f"torch {torch.__version__} · house procthor/{args.house_seed} ({len(house.rooms)} rooms, {len(house.objects)} objects)"
    )
    if args.only != "sapien":
        grid_section(args.steps, args.grid_seconds, args.grid_warmup, args.grid_pool)
    if args.only == "grid":
        return
    print(f"\n{'task':10} {'res':>4} {'raw render/s':>13} {'env steps/s':>12} {'env cost / raw':>15}")
    for task in ("PBRL-ObjectNav-v0", "PBRL-FleeNav-v0"):
        for res in (64, 224):
            env = gym.make(task, houses=[house], obs_mode="rgb", resolution=res, max_steps=10_000).unwrapped
            env.reset(seed=0)
            raw_render_rate(env, 20)
            pairs = []  # alternate raw and env so that a load change hits both; report the median pair
            for _ in range(args.pairs):
                raw = raw_render_rate(env, args.steps)
                pairs.append((raw / env_rate(env, args.steps), raw))
            ratio, raw = sorted(pairs)[len(pairs) // 2]
            spread = f"  ({min(p[0] for p in pairs):.2f}-{max(p[0] for p in pairs):.2f}x over {args.pairs})"
            print(
                f"{task.split('-')[1]:10} {res:>4} {raw:>13.0f} {raw / ratio:>12.0f} {ratio:>14.2f}x"
                + (spread if args.pairs > 1 else "")
            )
            env.close()


if __name__ == "__main__":
    main()
