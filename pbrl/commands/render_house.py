"""``pbrl render-house``: generate a house, roll out an agent, write its top-down map and a video.

pbrl render-house house.preset=robothor house.seed=3000001 agent=random
"""

from __future__ import annotations

import hydra
from omegaconf import DictConfig

from pbrl.commands import common


def check(c: dict) -> None:
    from pbrl.envs import TASK_IDS
    from pbrl.evaluation.house_tour import check_tour_config

    check_tour_config(c, TASK_IDS)


@hydra.main(version_base="1.3", config_path="pkg://pbrl.configs", config_name="render_house")
def app(cfg: DictConfig) -> None:
    from pbrl.evaluation.house_tour import render_house_tour

    common.print_result(render_house_tour(common.start(cfg)))


def main(argv: list[str]) -> int:
    return common.run_app(app, "render-house", argv)
