"""The demo's specialists one after another in this process, against side by side (session 33).

``pbrl demo`` trains its four ObjectNav specialists (``train.distill.objectnav.specialists`` of
``pbrl/configs/pipeline/full.yaml``) from the first run. Baseline: one after another in this process
(``train.parallel=1``). Against it: ``--parallel`` at a time, each in a spawned process
(``pbrl.commands.train.run_side_by_side``). Both start from the same first run (``--first-run``, the
demo's ``train/checkpoints/last.pt``), with this process's house caches primed the same way (a short
fine-tune in this process, as the demo's first run leaves them filled), and must end with the same
checkpoint tensors. A round is several minutes on 2 cores.

    python benchmarks/side_by_side.py --first-run outputs/demo/train/checkpoints/last.pt
"""

from __future__ import annotations

import argparse
import os
import platform
import shutil
import tempfile
import time
from pathlib import Path


def specialists(first_run: Path, out: Path) -> list[tuple[str, dict]]:
    """The demo's specialist configs (seed 0, ObjectNav) fine-tuned from ``first_run``, into ``out``."""
    from pbrl.commands.common import load_config
    from pbrl.commands.demo import train_runs
    from pbrl.configs import to_plain

    (out / "train" / "checkpoints").mkdir(parents=True)
    shutil.copy(first_run, out / "train" / "checkpoints" / "last.pt")
    c = to_plain(load_config("demo", [f"out_dir={out}"]))
    runs = [(name, cfg) for name, _, cfg in train_runs(c, "objectnav", 0, out) if name.startswith("specialist ")]
    for _, cfg in runs:
        cfg["logging"]["progress"] = False
    return runs


def tensors(run_dir: Path):
    import torch

    return torch.load(run_dir / "checkpoints" / "last.pt", weights_only=True)["model"]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--first-run", required=True, type=Path, help="the demo's first run: train/checkpoints/last.pt")
    ap.add_argument("--parallel", type=int, default=2)
    a = ap.parse_args()
    import torch

    from pbrl.commands.train import run, run_side_by_side

    with tempfile.TemporaryDirectory() as tmp:
        prime = specialists(a.first_run, Path(tmp) / "prime")[0][1]
        prime["collector"]["total_frames"] = 8192  # fills this process's house and field caches
        run(prime)
        seconds = {}
        for arm in ("one after another", "side by side"):
            runs = specialists(a.first_run, Path(tmp) / arm.replace(" ", "_"))
            t0 = time.perf_counter()
            if arm == "side by side":
                run_side_by_side(runs, a.parallel)
            else:
                for _, cfg in runs:
                    run(cfg)
            seconds[arm] = time.perf_counter() - t0
        for name, cfg in runs:
            other = Path(tmp) / "one_after_another" / Path(cfg["run_dir"]).name
            x, y = tensors(Path(cfg["run_dir"])), tensors(other)
            if x.keys() != y.keys() or not all(torch.equal(x[k], y[k]) for k in x):
                raise SystemExit(f"{name}: side by side ended with other tensors than one after another")
    base, new = seconds["one after another"], seconds["side by side"]
    print(
        f"{platform.processor() or platform.machine()}, {os.cpu_count()} cores, load {os.getloadavg()[0]:.2f}; "
        f"the demo's {len(runs)} specialists from {a.first_run}"
    )
    print("| one after another (baseline) | side by side | speed-up | same tensors |\n|---|---|---|---|")
    print(f"| {base:.0f} s | {new:.0f} s ({a.parallel} at a time) | **{base / new:.2f}x** | True |")


if __name__ == "__main__":
    main()
