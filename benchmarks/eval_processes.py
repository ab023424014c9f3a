"""Wall time of ``pbrl eval`` in one process against ``processes=N`` (the demo's eval and transfer stages).

Runs the same evaluation command alternately with ``processes=1`` (the baseline) and ``processes=N``,
``--repeats`` times each, and checks that every run wrote the same ``episodes.jsonl`` (and
``sweep.json``) byte for byte. The whole command is timed, process start-up, checkpoint loading and
env building included, since that is what a user waits for. Two presets of the demo's stages:

    python benchmarks/eval_processes.py --checkpoint CKPT --stage eval       # grid: 500 x 6 rows + sweep
    python benchmarks/eval_processes.py --checkpoint CKPT --stage transfer --replay EPISODES_JSONL
    python benchmarks/eval_processes.py ... --episodes 100 --repeats 1       # shorter
"""

from __future__ import annotations

import argparse
import filecmp
import os
import platform
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

PBRL = [sys.executable, "-m", "pbrl.cli", "eval"]


def command(a, out: Path, processes: int) -> list[str]:
    common = [f"checkpoint={a.checkpoint}", "env.max_steps=150", "env.house.preset=small", "seed=0"]
    if a.stage == "eval":
        stage = [f"episodes={a.episodes}", "plots=[sweep]", "sweep.points=6", f"sweep.episodes={a.sweep_episodes}"]
    else:
        stage = ["env.backend=sapien", f"episodes={a.episodes}", f"replay={a.replay}", "plots=[]"]
    return [*PBRL, *common, *stage, f"processes={processes}", f"out_dir={out}"]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--checkpoint", required=True, help="a grid-trained ObjectNav checkpoint (cpu_quick)")
    ap.add_argument("--stage", choices=("eval", "transfer"), default="eval")
    ap.add_argument("--replay", default=None, help="transfer: the grid table's episodes.jsonl")
    ap.add_argument("--episodes", type=int, default=None, help="per row (default: the demo's, 500 / 50)")
    ap.add_argument("--sweep-episodes", type=int, default=256)
    ap.add_argument("--processes", type=int, default=2)
    ap.add_argument("--repeats", type=int, default=1)
    a = ap.parse_args()
    if a.stage == "transfer" and not a.replay:
        ap.error("--stage transfer needs --replay (the grid table's episodes.jsonl)")
    a.episodes = a.episodes or (500 if a.stage == "eval" else 50)
    times: dict[int, list[float]] = {1: [], a.processes: []}
    files = ["episodes.jsonl"] + (["sweep.json"] if a.stage == "eval" else [])
    with tempfile.TemporaryDirectory() as tmp:
        first: dict[str, Path] = {}
        for rep in range(a.repeats):
            for n in (1, a.processes):
                out = Path(tmp) / f"p{n}_{rep}"
                t0 = time.perf_counter()
                subprocess.run(command(a, out, n), check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
                times[n].append(time.perf_counter() - t0)
                for f in files:
                    first.setdefault(f, out / f)
                    if not filecmp.cmp(first[f], out / f, shallow=False):
                        raise SystemExit(f"processes={n} wrote another {f} than the first run")
    base, new = statistics.median(times[1]), statistics.median(times[a.processes])
    print(
        f"{platform.processor() or platform.machine()}, {os.cpu_count()} cores, load {os.getloadavg()[0]:.2f}; "
        f"stage {a.stage}: {a.episodes} episodes x 6 rows"
        + (f" + sweep 6 points x {a.sweep_episodes}" if a.stage == "eval" else " (SAPIEN, replayed)")
    )
    print(f"| processes=1 (baseline) | processes={a.processes} | speed-up | same files |\n|---|---|---|---|")
    print(f"| {base:.1f} s | {new:.1f} s | **{base / new:.2f}x** | True ({', '.join(files)}) |")


if __name__ == "__main__":
    main()
