"""Procedural houses: data model, generator, presets and splits, navigation grid, scene builder."""

from pbrl.envs.houses.categories import CATEGORIES, PROCTHOR_TARGETS, ROBOTHOR_TARGETS, ROOM_TYPES
from pbrl.envs.houses.generator import generate_house, visible_goal_cells
from pbrl.envs.houses.grid import NavigationGrid
from pbrl.envs.houses.house import Door, House, ObjectInstance, Room, Wall
from pbrl.envs.houses.presets import PRESETS, HousePreset, get_preset

__all__ = [
    "CATEGORIES",
    "PROCTHOR_TARGETS",
    "ROBOTHOR_TARGETS",
    "ROOM_TYPES",
    "generate_house",
    "visible_goal_cells",
    "NavigationGrid",
    "Door",
    "House",
    "ObjectInstance",
    "Room",
    "Wall",
    "PRESETS",
    "HousePreset",
    "get_preset",
]
