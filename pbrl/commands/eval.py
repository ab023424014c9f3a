"""``pbrl eval``: the paper's K+1 prioritisation table (+ plots) of a policy, written to ``out_dir``.

pbrl eval checkpoint=runs/x/last.pt episodes=50
pbrl eval policy=scripted task=fleenav episodes=5 env.house.preset=small plots=[sweep,pareto,paths]
"""

from __future__ import annotations

import json
from pathlib import Path

import hydra
from omegaconf import DictConfig

from pbrl.commands import common


def check(c: dict) -> None:
    """Everything that can be known before an env is built: the values, the checkpoints, the house preset,
    the plots."""
    from pbrl.configs.checks import check_writable
    from pbrl.evaluation.evaluate import check_eval_inputs

    check_eval_inputs(c)
    check_writable(c["out_dir"], "out_dir", directory=True)


def run(c: dict) -> dict:
    """Evaluate, print the table, return the result (also the demo's eval stage)."""
    from pbrl.evaluation.evaluate import run_eval

    result = run_eval(c)
    print(Path(result["files"]["table_md"]).read_text(), flush=True)
    if "sweep_data" in result["files"]:
        print(sweep_lines(json.loads(Path(result["files"]["sweep_data"]).read_text())), flush=True)
    return result


def sweep_lines(sweep: dict) -> str:
    """The sweep's Spearman rho, effect size d and slope per objective, as ``pbrl eval`` prints them."""
    v = sweep["values"]
    head = (
        f"sweep ({sweep['method']}): Spearman rho between w_k and the mean episode return of objective k over "
        f"{len(v)} weights; effect size d = (mean at w_k={v[-1]:.2f} - mean at w_k={v[0]:.2f}) / pooled "
        "per-episode std; slope = objective k's return per unit of w_k (each episode's fit, mean ± s.e.):"
    )
    slope = sweep.get("slope") or {}
    rows = [
        f"  {o:<20} rho {r:+.3f}   d {sweep['effect_size'][o]:+.2f}"
        + (f"   slope {slope[o]['value']:+.3f} ± {slope[o]['se']:.3f}" if o in slope else "")
        for o, r in sweep["spearman"].items()
    ]
    return "\n".join([head, *rows])


@hydra.main(version_base="1.3", config_path="pkg://pbrl.configs", config_name="eval")
def app(cfg: DictConfig) -> None:
    common.print_result(run(common.start(cfg)))


def main(argv: list[str]) -> int:
    return common.run_app(app, "eval", argv)
