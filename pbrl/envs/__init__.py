"""Houses, ManiSkill navigation tasks, objectives and metrics.

Importing ``pbrl.envs`` registers ``PBRL-ObjectNav-v0`` and ``PBRL-FleeNav-v0`` with ManiSkill
(and so with gymnasium): ``gym.make("PBRL-ObjectNav-v0", obs_mode="rgb", house_preset="procthor")``.
"""

from pbrl.envs.tasks import ACTIONS, FLEENAV_OBJECTIVES, OBJECTNAV_OBJECTIVES, FleeNavEnv, ObjectNavEnv

TASK_IDS = {"objectnav": "PBRL-ObjectNav-v0", "fleenav": "PBRL-FleeNav-v0"}

__all__ = ["ACTIONS", "OBJECTNAV_OBJECTIVES", "FLEENAV_OBJECTIVES", "ObjectNavEnv", "FleeNavEnv", "TASK_IDS"]
