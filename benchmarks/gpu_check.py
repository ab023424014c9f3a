"""GPU checks of the paper path, one short run (``benchmarks/gpu_check.sh`` calls it):

1. ``envs``: ManiSkill's GPU backend, ObjectNav, ``num_envs`` 64 and 256, each env its own house
   (checked), random actions; env steps/s (all envs together) with the GPU named.
2. ``collectives``: a one-process ``cpu:gloo,cuda:nccl`` group all-reduces a CPU and a CUDA tensor
   (the DD-PPO backend: NCCL alone cannot reduce the CPU step counts).

``--cpu`` runs the same code on the CPU backend with one env (a local check of the script itself).

    python benchmarks/gpu_check.py envs --num-envs 64 256 --steps 50
    python benchmarks/gpu_check.py collectives
"""

from __future__ import annotations

import argparse
import json
import os
import socket
import sys
import time

os.environ.setdefault("MS_RENDERER_LOG_LEVEL", "error")


def device_name(cpu: bool) -> str:
    import torch

    if cpu or not torch.cuda.is_available():
        return "cpu (no CUDA)"
    return torch.cuda.get_device_name(0)


def env_rate(num_envs: int, steps: int, resolution: int, cpu: bool) -> dict:
    import gymnasium as gym
    import torch

    import pbrl.envs  # noqa: F401 - registers the tasks

    t0 = time.perf_counter()
    kwargs = {} if cpu else {"sim_backend": "gpu"}
    env = gym.make(
        "PBRL-ObjectNav-v0",
        num_envs=num_envs,
        house_preset="procthor",
        obs_mode="rgb",
        resolution=resolution,
        max_steps=10_000,
        **kwargs,
    ).unwrapped
    env.reset(seed=0)
    build = time.perf_counter() - t0
    houses = len({h.seed for h in env.houses})
    gen = torch.Generator().manual_seed(0)
    actions = torch.multinomial(
        torch.tensor([3.0, 1, 1, 0, 0.5, 0.5]), steps * num_envs, replacement=True, generator=gen
    ).reshape(steps, num_envs)
    for a in actions[:5]:  # warm-up (kernels, first renders)
        env.step(a.to(env.device))
    if not cpu:
        torch.cuda.synchronize()
    t0 = time.perf_counter()
    for a in actions[5:]:
        obs, *_ = env.step(a.to(env.device))
    rgb = obs["rgb"]
    if not cpu:
        torch.cuda.synchronize()
    dt = time.perf_counter() - t0
    out = {
        "num_envs": num_envs,
        "houses": houses,
        "own_house_each": houses == num_envs,
        "resolution": resolution,
        "steps": steps - 5,
        "env_steps_per_s": round(num_envs * (steps - 5) / dt, 1),
        "build_and_reset_s": round(build, 1),
        "rgb": list(rgb.shape),
        "rgb_device": str(rgb.device),
    }
    env.close()
    return out


def collectives(cpu: bool) -> dict:
    import torch
    import torch.distributed as dist

    from pbrl.training.distributed import process_group_backend

    device = torch.device("cpu" if cpu else "cuda")
    backend = process_group_backend(device)
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    os.environ.update(MASTER_ADDR="127.0.0.1", MASTER_PORT=str(port))
    dist.init_process_group(backend, rank=0, world_size=1)
    try:
        cpu_t = torch.tensor([1.5], dtype=torch.float64)
        dist.all_reduce(cpu_t)
        out = {"backend": backend, "cpu_all_reduce": float(cpu_t.item())}
        if not cpu:
            cuda_t = torch.ones(4, device=device)
            dist.all_reduce(cuda_t)
            torch.cuda.synchronize()
            out["cuda_all_reduce"] = cuda_t.tolist()
    finally:
        dist.destroy_process_group()
    return out


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("what", choices=("envs", "collectives"))
    ap.add_argument("--num-envs", type=int, nargs="+", default=[64, 256])
    ap.add_argument("--steps", type=int, default=50)
    ap.add_argument("--resolution", type=int, default=224)
    ap.add_argument("--cpu", action="store_true", help="the CPU backend with 1 env: check the script, not the GPU")
    args = ap.parse_args()
    print(f"device: {device_name(args.cpu)}", flush=True)
    if args.what == "collectives":
        print(json.dumps(collectives(args.cpu)), flush=True)
        return 0
    for n in [1] if args.cpu else args.num_envs:
        print(json.dumps(env_rate(n, args.steps, args.resolution, args.cpu)), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
