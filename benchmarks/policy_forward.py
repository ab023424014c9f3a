"""Frames/s of the promptable policy's forward step on CPU (small CNN @ 64×64 and CLIP RN50 @ 224×224).

For each visual encoder and batch size this times, interleaved within one run:

* ``reference`` — a bare 3-layer conv stack on a fixed 16×64×64 batch (the same workload in every row),
* ``encoder``   — the visual encoder alone on the row's frames,
* ``policy``    — one full policy step (encoder → goal fusion → weight encoder → GRU → actor),

and prints frames/s with two ratios: policy/encoder (what the rest of Fig. 2 costs on top of the
encoder) and policy/reference (machine-normalised speed, comparable across runs on other hosts).
Medians over ``--repeats`` rounds; the load average is reported because other processes on the
same cores distort CPU timings. ``--write`` puts the table into benchmarks/RESULTS.md under this
script's own heading.

    python benchmarks/policy_forward.py [--threads N [N ...]] [--repeats R] [--write]
"""

from __future__ import annotations

import argparse
import os
import platform
import statistics
import time
from pathlib import Path

import torch
from tensordict import TensorDict
from torch import nn

from pbrl.modules import make_actor_critic

HEADING = "## Policy forward on CPU (`benchmarks/policy_forward.py`)"
RESULTS = Path(__file__).with_name("RESULTS.md")
K, A, G = 5, 6, 16  # ObjectNav: 5 objectives, 6 actions, 16 target categories


def reference_stack() -> tuple[nn.Module, torch.Tensor]:
    net = nn.Sequential(
        nn.Conv2d(3, 32, 3, stride=2, padding=1),
        nn.ReLU(),
        nn.Conv2d(32, 64, 3, stride=2, padding=1),
        nn.ReLU(),
        nn.Conv2d(64, 64, 3, stride=2, padding=1),
        nn.ReLU(),
    )
    return net, torch.rand(16, 3, 64, 64)


def observation(batch: int, size: int) -> TensorDict:
    return TensorDict(
        {
            "rgb": torch.randint(0, 256, (batch, size, size, 3), dtype=torch.uint8),
            "goal": torch.randint(0, G, (batch,)),
            "reward_weights": torch.distributions.Dirichlet(torch.ones(K)).sample((batch,)),
            "is_init": torch.zeros(batch, 1, dtype=torch.bool),
            "recurrent_state": torch.zeros(batch, 1, 512),
        },
        [batch],
    )


def seconds(fn, *args) -> float:
    start = time.perf_counter()
    fn(*args)
    return time.perf_counter() - start


def measure(encoder_name: str, size: int, batch: int, repeats: int, ref) -> dict:
    torch.manual_seed(0)
    model = make_actor_critic({"visual_encoder": {"name": encoder_name}}, num_objectives=K, num_actions=A, num_goals=G)
    model.eval()
    policy, encoder = model.get_policy_operator(), model.visual_encoder
    td = observation(batch, size)
    ref_net, ref_x = ref
    for _ in range(2):  # warm-up (oneDNN primitive creation)
        policy(td.clone()), encoder(td.clone()), ref_net(ref_x)
    t_ref, t_enc, t_pol = [], [], []
    for _ in range(repeats):
        t_ref.append(seconds(ref_net, ref_x))
        t_enc.append(seconds(encoder, td.clone()))
        t_pol.append(seconds(policy, td.clone()))
    # Ratios are medians of per-round ratios: each round's three timings share the same machine load.
    return {
        "ref": ref_x.shape[0] / statistics.median(t_ref),
        "encoder": batch / statistics.median(t_enc),
        "policy": batch / statistics.median(t_pol),
        "policy/encoder": statistics.median(e / p for e, p in zip(t_enc, t_pol)),
        "policy/reference": statistics.median((r / ref_x.shape[0]) / (p / batch) for r, p in zip(t_ref, t_pol)),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--threads", type=int, nargs="+", default=[torch.get_num_threads()])
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--batches", type=int, nargs="+", default=[1, 16])
    parser.add_argument("--write", action="store_true", help="write the table into benchmarks/RESULTS.md")
    args = parser.parse_args()
    ref = reference_stack()
    load_before = os.getloadavg()[0]
    rows = []
    with torch.inference_mode():
        for threads in args.threads:
            torch.set_num_threads(threads)
            for name, size in (("small_cnn", 64), ("clip_rn50", 224)):
                for batch in args.batches:
                    r = measure(name, size, batch, args.repeats, ref)
                    rows.append((threads, f"{name} @ {size}", batch, r))
                    print(
                        f"{threads} thread(s) {name:>9} @ {size:3d}  batch {batch:2d}: policy {r['policy']:8.1f} fps  "
                        f"encoder {r['encoder']:8.1f} fps  policy/encoder {r['policy/encoder']:.3f}  "
                        f"policy/reference {r['policy/reference']:.4f}  (reference {r['ref']:.0f} fps)",
                        flush=True,
                    )
    load_after = os.getloadavg()[0]
    cpu = next(
        (
            line.split(":", 1)[1].strip()
            for line in Path("/proc/cpuinfo").read_text().splitlines()
            if line.startswith("model name")
        ),
        platform.processor(),
    )
    command = "python benchmarks/policy_forward.py " + " ".join(
        [
            f"--threads {' '.join(map(str, args.threads))}",
            f"--repeats {args.repeats}",
            f"--batches {' '.join(map(str, args.batches))}",
            "--write",
        ]
    )
    lines = [
        HEADING,
        "",
        f"`{command}`",
        "",
        f"CPU: {cpu}, {os.cpu_count()} cores, torch {torch.__version__}; median of {args.repeats} interleaved "
        f"rounds, random weights, `torch.inference_mode`, one policy step (GRU included, ObjectNav sizes: "
        f"K={K}, {A} actions, {G} goals, codebook). Load average {load_before:.2f} → {load_after:.2f} "
        "(other processes shared these cores: absolute figures are pessimistic and noisy, the ratios less so).",
        "Ratios are medians of per-round ratios. Reference = a bare 3-conv stack (3→32→64→64, stride 2) on "
        "16×64×64 frames, timed in the same rounds; policy/reference = policy frames/s over reference frames/s.",
        "",
        "| threads | visual encoder | batch | policy frames/s | encoder frames/s | policy / encoder | policy / reference |",
        "|---:|---|---:|---:|---:|---:|---:|",
    ]
    for threads, label, batch, r in rows:
        lines.append(
            f"| {threads} | {label} | {batch} | {r['policy']:.1f} | {r['encoder']:.1f} | {r['policy/encoder']:.3f} | {r['policy/reference']:.4f} |"
        )
    section = "\n".join(lines) + "\n"
    print()
    print(section)
    if args.write:
        write_section(section)


def write_section(section: str) -> None:
    """Replace this script's section of RESULTS.md (or append it), leaving other sections alone."""
    text = RESULTS.read_text() if RESULTS.exists() else "# Benchmark results\n"
    start = text.find(HEADING)
    if start < 0:
        text = text.rstrip("\n") + "\n\n" + section
    else:
        end = text.find("\n## ", start + len(HEADING))
        text = text[:start] + section + ("" if end < 0 else text[end:])
    RESULTS.write_text(text)


if __name__ == "__main__":
    main()
