"""Recording overhead and reader speed of the MCAP episode datasets (pbrl.data).

Same run, same seeds, interleaved: episode i runs once without recording and once with
:class:`EpisodeRecorder` writing it (what ``pbrl record`` does); the ratio of their episodes/s is the
recording overhead (goal ≤ 1.2×). Each of those episodes starts with a seeded reset that rebuilds
its house, so a second pass times rollouts in one house against rollouts + writes in the same loop
(the overhead where stepping, not house building, dominates). Then the reader on a file of ``--copies`` × the recorded episodes:
episodes/s with full decode (JPEG frames → ``rgb``), without images, and summaries only (the
preference learners' path), against the writer's own episodes/s.

    .venv/bin/python benchmarks/recording.py [--episodes 6] [--max-steps 100] [--resolution 64]
        [--policy scripted|untrained] [--copies 20]
"""

from __future__ import annotations

import argparse
import os
import platform
import tempfile
import time
from pathlib import Path

os.environ.setdefault("MS_RENDERER_LOG_LEVEL", "error")

import torch  # noqa: E402
from torchrl.envs.utils import ExplorationType, set_exploration_type  # noqa: E402

from pbrl.data import EpisodeDataset, EpisodeRecorder  # noqa: E402
from pbrl.data.record import ScriptedLogits  # noqa: E402
from pbrl.envs.torchrl_env import make_env  # noqa: E402
from pbrl.evaluation.rollout import EpisodeRunner, navigation_env, with_fixed_weights  # noqa: E402


def build(args):
    env = make_env(
        {
            "task": "objectnav",
            "resolution": args.resolution,
            "max_steps": args.max_steps,
            "house": {"preset": args.preset, "split": "val"},
            "reward_weights": {"mode": "none"},
        }
    )
    if args.policy == "scripted":
        return env, ScriptedLogits(env, random_prob=0.1)
    from pbrl.training.env_factory import untrained_policy

    env, ac = untrained_policy(env, {}, len(env.objectives))
    return env, ac.get_policy_operator()


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--episodes", type=int, default=6)
    ap.add_argument("--max-steps", type=int, default=100)
    ap.add_argument("--resolution", type=int, default=64)
    ap.add_argument("--preset", default="small")
    ap.add_argument("--policy", default="scripted", choices=["scripted", "untrained"])
    ap.add_argument("--image-format", default="jpeg", choices=["jpeg", "png"])
    ap.add_argument("--copies", type=int, default=20, help="reader file = this many copies of the recorded episodes")
    args = ap.parse_args()
    torch.set_num_threads(1)
    print(
        f"machine: {platform.node()} · {os.cpu_count()} CPUs · torch {torch.__version__} · objectnav/{args.preset} "
        f"{args.resolution}² · max {args.max_steps} steps · policy {args.policy} · {args.image_format}"
    )
    env, policy = build(args)
    nav = navigation_env(env)
    objectives = tuple(nav.OBJECTIVES)
    w = [1.0 / len(objectives)] * len(objectives)
    tmp = Path(tempfile.mkdtemp(prefix="pbrl_recording_"))
    rec = EpisodeRecorder(
        tmp / "rec.mcap",
        task="objectnav",
        objectives=objectives,
        target_categories=nav.target_categories,
        image_format=args.image_format,
    )
    kept, write_s = [], [0.0]

    def write(result):
        t0 = time.perf_counter()
        rec.write_episode(result.trajectory, house=nav.houses[result.index], metadata={"seed": result.seed})
        write_s[0] += time.perf_counter() - t0
        kept.append((result.trajectory, nav.houses[result.index]))

    plain = EpisodeRunner(env, policy, objectives, deterministic=False)
    recording = EpisodeRunner(env, policy, objectives, deterministic=False, on_episode=write)
    plain.run(w, 1, seed=10_000)  # warm-up (first render, first house)
    t_plain = t_rec = 0.0
    steps = 0
    for i in range(args.episodes):
        t0 = time.perf_counter()
        (a,) = plain.run(w, 1, seed=i)
        t1 = time.perf_counter()
        (b,) = recording.run(w, 1, seed=i)
        t2 = time.perf_counter()
        assert a.steps == b.steps and a.sub_rewards == b.sub_rewards, "the same seed must give the same episode"
        t_plain, t_rec, steps = t_plain + t1 - t0, t_rec + t2 - t1, steps + a.steps
    # the same without the seeded reset (house rebuild) per episode: rollouts in one house, each
    # followed by writing it; time of the rollouts alone vs rollouts + writes, same loop
    env_w = with_fixed_weights(env, w)
    t_roll = t_write = 0.0
    steady_steps = 0
    with torch.no_grad(), set_exploration_type(ExplorationType.RANDOM):
        env_w.set_seed(123)
        for _ in range(args.episodes):
            t0 = time.perf_counter()
            td = env_w.rollout(args.max_steps + 1, policy, break_when_any_done=True)
            t1 = time.perf_counter()
            rec.write_episode(td, house=nav.houses[0])
            t_roll, t_write = t_roll + t1 - t0, t_write + time.perf_counter() - t1
            steady_steps += td.numel()
    rec.close()
    env.close()
    n = args.episodes
    size = (tmp / "rec.mcap").stat().st_size
    print(f"\n{'':34} {'episodes/s':>11} {'steps/s':>9}")
    print(f"{'rollout, no recording':34} {n / t_plain:11.2f} {steps / t_plain:9.1f}")
    print(f"{'rollout + recording':34} {n / t_rec:11.2f} {steps / t_rec:9.1f}")
    print(
        f"recording overhead: {t_rec / t_plain:.3f}x (goal <= 1.2x) · writer alone {write_s[0] / steps * 1e3:.3f} ms/step, "
        f"{n / write_s[0]:.1f} episodes/s · {steps / n:.1f} steps/episode · {size / rec.num_episodes / 1e3:.1f} kB/episode"
    )

    print(
        f"\none house, no seeded reset ({steady_steps} steps): rollout {steady_steps / t_roll:.1f} steps/s, "
        f"rollout + recording {steady_steps / (t_roll + t_write):.1f} steps/s · overhead "
        f"{(t_roll + t_write) / t_roll:.3f}x · writer {t_write / steady_steps * 1e3:.3f} ms/step"
    )

    big = tmp / "big.mcap"
    t0 = time.perf_counter()
    with EpisodeRecorder(
        big,
        task="objectnav",
        objectives=objectives,
        target_categories=nav.target_categories,
        image_format=args.image_format,
    ) as r:
        for _ in range(args.copies):
            for td, house in kept:
                r.write_episode(td, house=house)
    t_write = time.perf_counter() - t0
    total = args.copies * n
    rows = [("writer (baseline)", t_write)]
    for name, fn in (
        ("reader, full decode", lambda: sum(1 for _ in EpisodeDataset(big))),
        ("reader, no images", lambda: sum(1 for _ in EpisodeDataset(big, decode_images=False))),
        ("reader, summaries only", lambda: sum(1 for _ in EpisodeDataset(big).summaries())),
    ):
        t0 = time.perf_counter()
        assert fn() == total
        rows.append((name, time.perf_counter() - t0))
    print(f"\nfile of {total} episodes ({big.stat().st_size / 1e6:.1f} MB):")
    print(f"{'':26} {'episodes/s':>11} {'vs writer':>10}")
    for name, t in rows:
        print(f"{name:26} {total / t:11.1f} {t_write / t:9.2f}x")
    for f in tmp.iterdir():
        f.unlink()
    tmp.rmdir()


if __name__ == "__main__":
    main()
