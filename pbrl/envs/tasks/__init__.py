"""ManiSkill navigation tasks; importing this module registers PBRL-ObjectNav-v0 and PBRL-FleeNav-v0."""

from pbrl.envs.tasks.fleenav import FleeNavEnv, FleeNavRules
from pbrl.envs.tasks.navigation import ACTIONS, HouseNavigationEnv
from pbrl.envs.tasks.objectives import FLEENAV_OBJECTIVES, OBJECTNAV_OBJECTIVES
from pbrl.envs.tasks.objectnav import ObjectNavEnv, ObjectNavRules

#: task -> its rules (one implementation for the SAPIEN env and the grid backend)
RULES = {"objectnav": ObjectNavRules, "fleenav": FleeNavRules}
#: task -> the episode metrics a step reports (valid where the episode ended)
EPISODE_METRICS = {task: rules.METRICS for task, rules in RULES.items()}
#: every task's episode metrics, each once (for code that reads whichever a step has)
ALL_EPISODE_METRICS = tuple(dict.fromkeys(m for metrics in EPISODE_METRICS.values() for m in metrics))

__all__ = [
    "ACTIONS",
    "HouseNavigationEnv",
    "ObjectNavEnv",
    "FleeNavEnv",
    "OBJECTNAV_OBJECTIVES",
    "FLEENAV_OBJECTIVES",
    "RULES",
    "EPISODE_METRICS",
    "ALL_EPISODE_METRICS",
]
