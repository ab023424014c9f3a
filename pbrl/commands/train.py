"""``pbrl train``: multi-objective PPO (paper Sec. 3.2), the Hydra app over ``pbrl/configs/train.yaml``
(configs are read from the ``pbrl.configs`` module, so it works from an installed package).

    pbrl train experiment=cpu_quick
    pbrl train -m baseline=prioritized baseline.objective=0,1,2,3,4
"""

from __future__ import annotations

import os

import hydra
from omegaconf import DictConfig

from pbrl.commands import common

#: ``pbrl train task=X`` -> the model group task X needs when the command line names no ``model=`` and no
#: ``experiment=`` (a task config cannot override the model group itself: Hydra applies a config's
#: defaults overrides only to entries listed before it, and ``task`` is first in train.yaml's defaults).
TASK_MODELS = {"mo_gym": "state_mlp"}


def train_overrides(overrides: list[str]) -> list[str]:
    """``overrides`` plus ``model=<TASK_MODELS[task]>`` where the task needs a model the defaults do not pick."""

    def value(key):
        found = [o.split("=", 1)[1] for o in overrides if o.lstrip("+~").split("=", 1)[0] == key and "=" in o]
        return found[-1] if found else None

    task = value("task")
    if task in TASK_MODELS and value("model") is None and value("experiment") is None:
        return [f"model={TASK_MODELS[task]}", *overrides]
    return overrides


def run(c: dict) -> dict:
    """Train (or resume / find finished) the run of the plain config ``c``; prints one summary line."""
    os.environ.setdefault("MS_RENDERER_LOG_LEVEL", "error")
    from pbrl.training.ppo import train

    ranks = int(c.get("ranks") or 1)
    if ranks > 1 and "WORLD_SIZE" not in os.environ:  # launch the ranks here (under torchrun they exist)
        import json
        from pathlib import Path

        from pbrl.training.config import check_train_config
        from pbrl.training.distributed import launch_local

        check_train_config(c)  # bad input: one error here, not one per rank
        launch_local(train, c, ranks)
        summary = json.loads((Path(c["run_dir"]) / "summary.json").read_text())
    else:
        summary = train(c)
    print(f"pbrl train: {summary['frames']} frames, {summary['updates']} updates; checkpoint {summary['checkpoint']}")
    return summary


def compose(overrides: list[str], run_dir) -> dict:
    """The train config of ``overrides`` as plain dicts, with ``run_dir`` set (outside a Hydra run there is
    no ``hydra:runtime.output_dir`` to take it from): the demo's train stage."""
    from omegaconf import OmegaConf

    cfg = common.load_config("train", train_overrides(list(overrides)))
    OmegaConf.update(cfg, "run_dir", str(run_dir))
    return common.to_plain(cfg)


@hydra.main(version_base="1.3", config_path="pkg://pbrl.configs", config_name="train")
def app(cfg: DictConfig) -> None:
    run(common.to_plain(cfg))


def main(argv: list[str]) -> int:
    """``pbrl train <argv>``; from Python a failing job is Hydra's report on stderr and ``SystemExit(1)``
    unless ``HYDRA_FULL_ERROR`` is set (``pbrl.cli.command_line`` sets it and reports one line)."""
    return common.run_app(app, "train", train_overrides(list(argv)), raise_errors=False)
