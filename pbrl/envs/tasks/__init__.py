"""ManiSkill navigation tasks; importing this module registers PBRL-ObjectNav-v0 and PBRL-FleeNav-v0."""

from pbrl.envs.tasks.fleenav import FleeNavEnv
from pbrl.envs.tasks.navigation import ACTIONS, HouseNavigationEnv
from pbrl.envs.tasks.objectives import FLEENAV_OBJECTIVES, OBJECTNAV_OBJECTIVES
from pbrl.envs.tasks.objectnav import ObjectNavEnv

__all__ = ["ACTIONS", "HouseNavigationEnv", "ObjectNavEnv", "FleeNavEnv", "OBJECTNAV_OBJECTIVES", "FLEENAV_OBJECTIVES"]
