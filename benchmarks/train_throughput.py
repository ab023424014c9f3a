"""Training frames/s for the ``cpu_quick`` preset beside bare env stepping in the same run.

Bare: the same env workers (TorchRL ``ParallelEnv``) driven by a TorchRL ``Collector`` with a random
policy, no learning. Train: ``pbrl train experiment=cpu_quick`` for the same number of frames. The
ratio train/bare is the learner's overhead (goal: training at >= 50% of bare env speed).

``--variant`` trains the same preset again with other overrides, in the same run, and prints its
frames/s as a ratio to the preset's (e.g. the update's threads, or two DD-PPO ranks of 64 envs each):

    .venv/bin/python benchmarks/train_throughput.py [--frames 6144] [--task objectnav]
    .venv/bin/python benchmarks/train_throughput.py --frames 163840 --skip-frames 60000 \
        --variant update_threads=1 --variant "ranks=2 env.num_envs=64"
"""

from __future__ import annotations

import argparse
import functools
import json
import os
import tempfile
import time

import torch


def compose(task: str, frames: int, run_dir: str, extra: tuple[str, ...] = ()):
    from hydra import compose as hydra_compose
    from hydra import initialize_config_module

    with initialize_config_module(config_module="pbrl.configs", version_base="1.3"):
        return hydra_compose(
            "train",
            overrides=[
                "experiment=cpu_quick",
                f"task={task}",
                f"collector.total_frames={frames}",
                f"run_dir={run_dir}",
                "logging.wandb=false",
                "logging.progress=false",
                f"checkpoint.every_frames={10 * frames}",
                *extra,
            ],
        )


def bare_fps(cfg, frames: int) -> float:
    from torchrl.collectors import Collector
    from torchrl.envs import ParallelEnv

    from pbrl.training.config import to_plain
    from pbrl.training.env_factory import make_policy_env

    c = to_plain(cfg)
    workers = int(c["collector"]["num_workers"])
    fn = functools.partial(make_policy_env, c["env"])
    env = ParallelEnv(workers, fn, mp_start_method="spawn") if workers > 1 else fn()
    per_batch = workers * int(c["env"].get("num_envs", 1)) * int(c["algo"]["rollout_length"])
    collector = Collector(env, None, frames_per_batch=per_batch, total_frames=frames + per_batch)
    it = iter(collector)
    next(it)  # start-up (worker spawn, first reset) is not measured
    t0, n = time.perf_counter(), 0
    for batch in it:
        n += batch.numel()
    dt = time.perf_counter() - t0
    collector.shutdown()
    return n / dt


def train_fps(cfg, skip_frames: int = 0) -> float:
    from pbrl.commands.train import run
    from pbrl.training.config import to_plain

    summary_t0 = time.perf_counter()
    summary = run(to_plain(cfg))  # as `pbrl train` does: ranks > 1 are launched here
    wall = time.perf_counter() - summary_t0
    rows = [json.loads(x) for x in open(os.path.join(summary["run_dir"], "metrics.jsonl"))]
    # steady state: from the end of the first update (spawn, first reset), as for the bare run, or from
    # the first logged update at or past --skip-frames, to the last one
    start = next(r for r in rows if r["frames"] >= skip_frames) if skip_frames else rows[0]
    end = rows[-1]
    print(f"  train wall {wall:.1f}s for {summary['frames']} frames (incl. start-up)")
    return (end["frames"] - start["frames"]) / (end["time"] - start["time"])


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--frames", type=int, default=6144)
    p.add_argument("--task", default="objectnav")
    p.add_argument("--skip-frames", type=int, default=0, help="time training only after this many frames")
    p.add_argument("--variant", action="append", default=[], help="overrides (space-separated) to compare")
    args = p.parse_args()
    torch.set_num_threads(1)
    os.environ.setdefault("MS_RENDERER_LOG_LEVEL", "error")
    with tempfile.TemporaryDirectory() as tmp:
        cfg = compose(args.task, args.frames, os.path.join(tmp, "run"))
        bare = bare_fps(cfg, args.frames)
        trained = train_fps(cfg, args.skip_frames)
        variants = []
        for k, v in enumerate(args.variant):
            vcfg = compose(args.task, args.frames, os.path.join(tmp, f"variant{k}"), tuple(v.split()))
            variants.append((v, train_fps(vcfg, args.skip_frames)))
            torch.set_num_threads(1)
    print(
        f"cpu_quick {args.task}: bare env {bare:.0f} frames/s, training {trained:.0f} frames/s, "
        f"ratio train/bare {trained / bare:.2f} (goal >= 0.50)"
    )
    for v, fps in variants:
        print(f"  variant {v}: training {fps:.0f} frames/s, {fps / trained:.2f}x the preset's")


if __name__ == "__main__":
    main()
