"""Env steps/s for both tasks at 64x64 and 224x224, beside raw SAPIEN camera render + readback of
the same scene in the same run (the baseline). Goal: the env costs at most 1.3x the raw render.

    .venv/bin/python benchmarks/env_throughput.py [--steps 300] [--house-seed 3]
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
    rc = env.scene.sensors["agent_view"].camera._render_cameras[0]
    rng = np.random.default_rng(0)
    t0 = time.perf_counter()
    for i in range(steps):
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


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--steps", type=int, default=300)
    ap.add_argument("--house-seed", type=int, default=3)
    args = ap.parse_args()
    torch.set_num_threads(1)
    house = generate_house(args.house_seed, "procthor")
    print(f"machine: {platform.node()} · {os.cpu_count()} CPUs · {platform.processor() or platform.machine()} · "
          f"torch {torch.__version__} · house procthor/{args.house_seed} ({len(house.rooms)} rooms, {len(house.objects)} objects)")
    print(f"{'task':10} {'res':>4} {'raw render/s':>13} {'env steps/s':>12} {'env cost / raw':>15}")
    for task in ("PBRL-ObjectNav-v0", "PBRL-FleeNav-v0"):
        for res in (64, 224):
            env = gym.make(task, houses=[house], obs_mode="rgb", resolution=res, max_steps=10_000).unwrapped
            env.reset(seed=0)
            raw_render_rate(env, 20)
            raw = raw_render_rate(env, args.steps)
            rate = env_rate(env, args.steps)
            print(f"{task.split('-')[1]:10} {res:>4} {raw:>13.0f} {rate:>12.0f} {raw / rate:>14.2f}x")
            env.close()


if __name__ == "__main__":
    main()
