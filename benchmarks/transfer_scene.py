"""SAPIEN transfer: one scene build per replayed episode against one per row (session 32).

A replayed table (``pbrl eval env.backend=sapien replay=…``) runs every row of an episode before the
next episode, and a reset naming the house that the scene holds keeps the scene
(``HouseNavigationEnv._holds_house``). The baseline, measured in the same process and run, rebuilds
the house at every reset (``_holds_house`` patched to False: the cost of a rebuild per row, as before
session 32). Both run in one process (``processes=1``), alternately, ``--repeats`` times each after a
warm-up; every run must write the same ``episodes.jsonl``.

    python benchmarks/transfer_scene.py --checkpoint CKPT --replay <grid eval>/episodes.jsonl --episodes 10
"""

from __future__ import annotations

import argparse
import contextlib
import filecmp
import os
import platform
import statistics
import tempfile
import time
from pathlib import Path
from unittest import mock


def run(a, out: Path, keep_scene: bool) -> float:
    from pbrl.commands.common import load_config
    from pbrl.configs import to_plain
    from pbrl.envs.tasks.navigation import HouseNavigationEnv
    from pbrl.evaluation.evaluate import run_eval

    cfg = load_config(
        "eval",
        [
            f"checkpoint={a.checkpoint}",
            "env.max_steps=150",
            "env.house.preset=small",
            "seed=0",
            "env.backend=sapien",
            f"episodes={a.episodes}",
            f"replay={a.replay}",
            "plots=[]",
            "processes=1",
            f"out_dir={out}",
        ],
    )
    cfg = to_plain(cfg)
    rebuild = mock.patch.object(HouseNavigationEnv, "_holds_house", lambda self, seed: False)
    t0 = time.perf_counter()
    with contextlib.nullcontext() if keep_scene else rebuild:
        run_eval(cfg)
    return time.perf_counter() - t0


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--checkpoint", required=True, help="a grid-trained ObjectNav checkpoint (cpu_quick)")
    ap.add_argument("--replay", required=True, help="the grid table's episodes.jsonl")
    ap.add_argument("--episodes", type=int, default=10, help="replayed episodes per row")
    ap.add_argument("--repeats", type=int, default=2)
    a = ap.parse_args()
    times: dict[bool, list[float]] = {False: [], True: []}
    with tempfile.TemporaryDirectory() as tmp:
        first = Path(tmp) / "warm"
        run(a, first, True)  # imports, the render device, the checkpoint's first load
        for rep in range(a.repeats):
            for keep in (False, True):
                out = Path(tmp) / f"{'keep' if keep else 'rebuild'}_{rep}"
                times[keep].append(run(a, out, keep))
                if not filecmp.cmp(first / "episodes.jsonl", out / "episodes.jsonl", shallow=False):
                    raise SystemExit(f"{out.name} wrote another episodes.jsonl than the warm-up run")
    base, new = statistics.median(times[False]), statistics.median(times[True])
    print(
        f"{platform.processor() or platform.machine()}, {os.cpu_count()} cores, load {os.getloadavg()[0]:.2f}; "
        f"{a.episodes} replayed episodes x 6 rows in SAPIEN, one process, median of {a.repeats}"
    )
    print("| a build per row (baseline) | a build per episode | speed-up | same files |\n|---|---|---|---|")
    print(f"| {base:.1f} s | {new:.1f} s | **{base / new:.2f}x** | True (episodes.jsonl) |")


if __name__ == "__main__":
    main()
