"""Object categories: the ObjectNav targets, furniture, their shapes, colours and room priors.

Every category is drawn from SAPIEN primitives (boxes, spheres, capsules, cylinders). Each target
category has its own silhouette and colour family, so that a camera-only policy can tell them apart;
colours vary within the family from house to house.
"""

from __future__ import annotations

from dataclasses import dataclass

# The paper's ObjectNav target categories (ProcTHOR: 16; RoboTHOR: the same minus four).
PROCTHOR_TARGETS: tuple[str, ...] = (
    "AlarmClock",
    "Apple",
    "BaseballBat",
    "BasketBall",
    "Bed",
    "Bowl",
    "Chair",
    "GarbageCan",
    "HousePlant",
    "Laptop",
    "Mug",
    "Sofa",
    "SprayBottle",
    "Television",
    "Toilet",
    "Vase",
)
ROBOTHOR_TARGETS: tuple[str, ...] = tuple(c for c in PROCTHOR_TARGETS if c not in ("Bed", "Chair", "Sofa", "Toilet"))
ROOM_TYPES: tuple[str, ...] = ("kitchen", "living_room", "bedroom", "bathroom")


@dataclass(frozen=True)
class CategorySpec:
    """Size (x, y, z extents in metres, before yaw), colour family and how the object is placed.

    placement: "floor" (stands on the floor, is an obstacle), "surface" (small object that goes on a
    receptacle or, less often, the floor), "on_stand" (television: always on a TV stand).
    receptacle: furniture whose top holds small objects.
    """

    size: tuple[float, float, float]
    colors: tuple[tuple[float, float, float], ...]
    placement: str = "floor"
    receptacle: bool = False
    against_wall: bool = True


CATEGORIES: dict[str, CategorySpec] = {
    # --- targets -------------------------------------------------------------------------------
    "AlarmClock": CategorySpec((0.16, 0.08, 0.12), ((0.85, 0.1, 0.1), (0.95, 0.45, 0.05)), "surface"),
    "Apple": CategorySpec((0.09, 0.09, 0.09), ((0.8, 0.05, 0.05), (0.35, 0.75, 0.15)), "surface"),
    "BaseballBat": CategorySpec((0.80, 0.07, 0.07), ((0.80, 0.62, 0.38), (0.55, 0.35, 0.18)), "surface"),
    "BasketBall": CategorySpec((0.24, 0.24, 0.24), ((0.95, 0.45, 0.05), (0.85, 0.35, 0.1)), "surface"),
    "Bed": CategorySpec((1.40, 2.00, 0.95), ((0.2, 0.35, 0.8), (0.55, 0.25, 0.6), (0.15, 0.55, 0.55))),
    "Bowl": CategorySpec((0.20, 0.20, 0.07), ((0.95, 0.95, 0.95), (0.3, 0.8, 0.9)), "surface"),
    "Chair": CategorySpec((0.45, 0.45, 0.90), ((0.45, 0.28, 0.12), (0.25, 0.25, 0.25)), against_wall=False),
    "GarbageCan": CategorySpec((0.32, 0.32, 0.45), ((0.35, 0.38, 0.35), (0.1, 0.35, 0.15))),
    "HousePlant": CategorySpec((0.40, 0.40, 0.80), ((0.1, 0.6, 0.1), (0.2, 0.45, 0.05))),
    "Laptop": CategorySpec((0.34, 0.24, 0.22), ((0.75, 0.75, 0.78), (0.08, 0.08, 0.1)), "surface"),
    "Mug": CategorySpec((0.11, 0.08, 0.10), ((0.95, 0.85, 0.1), (0.1, 0.3, 0.9)), "surface"),
    "Sofa": CategorySpec((2.00, 0.90, 0.85), ((0.2, 0.5, 0.2), (0.45, 0.2, 0.5), (0.6, 0.15, 0.15))),
    "SprayBottle": CategorySpec((0.08, 0.08, 0.24), ((0.1, 0.6, 0.95), (0.1, 0.9, 0.5)), "surface"),
    "Television": CategorySpec((1.00, 0.10, 0.62), ((0.05, 0.05, 0.05), (0.15, 0.15, 0.2)), "on_stand"),
    "Toilet": CategorySpec((0.40, 0.65, 0.75), ((0.97, 0.97, 0.97), (0.85, 0.9, 0.95))),
    "Vase": CategorySpec((0.14, 0.14, 0.32), ((0.55, 0.1, 0.7), (0.0, 0.55, 0.55)), "surface"),
    # --- furniture (not targets) -----------------------------------------------------------------
    "Counter": CategorySpec((1.80, 0.60, 0.90), ((0.85, 0.82, 0.75), (0.35, 0.3, 0.28)), receptacle=True),
    "Fridge": CategorySpec((0.75, 0.70, 1.80), ((0.9, 0.9, 0.92), (0.6, 0.62, 0.65))),
    "DiningTable": CategorySpec(
        (1.20, 0.80, 0.75), ((0.55, 0.38, 0.2), (0.75, 0.6, 0.4)), receptacle=True, against_wall=False
    ),
    "TVStand": CategorySpec((1.20, 0.40, 0.50), ((0.3, 0.2, 0.12), (0.2, 0.2, 0.2)), receptacle=True),
    "CoffeeTable": CategorySpec(
        (1.00, 0.55, 0.42), ((0.5, 0.33, 0.18), (0.8, 0.8, 0.78)), receptacle=True, against_wall=False
    ),
    "Shelf": CategorySpec((0.90, 0.35, 1.00), ((0.6, 0.45, 0.3), (0.9, 0.9, 0.88)), receptacle=True),
    "Desk": CategorySpec((1.20, 0.60, 0.75), ((0.6, 0.45, 0.28), (0.3, 0.3, 0.3)), receptacle=True),
    "Dresser": CategorySpec((1.00, 0.50, 0.90), ((0.5, 0.32, 0.2), (0.85, 0.85, 0.8)), receptacle=True),
    "SinkCounter": CategorySpec((0.80, 0.50, 0.85), ((0.92, 0.92, 0.92), (0.6, 0.5, 0.4)), receptacle=True),
    # --- clutter (not targets; only in presets with clutter) ------------------------------------
    "Book": CategorySpec((0.22, 0.16, 0.05), ((0.6, 0.15, 0.15), (0.15, 0.3, 0.6), (0.2, 0.5, 0.3)), "surface"),
    "Plate": CategorySpec((0.24, 0.24, 0.025), ((0.95, 0.95, 0.92), (0.85, 0.75, 0.55)), "surface"),
    "Cup": CategorySpec((0.08, 0.08, 0.10), ((0.9, 0.9, 0.9), (0.5, 0.7, 0.85)), "surface"),
    "Candle": CategorySpec((0.07, 0.07, 0.14), ((0.95, 0.92, 0.8), (0.85, 0.3, 0.3)), "surface"),
    "Box": CategorySpec((0.25, 0.18, 0.12), ((0.7, 0.55, 0.35), (0.3, 0.3, 0.35)), "surface"),
    "Bottle": CategorySpec((0.07, 0.07, 0.26), ((0.2, 0.5, 0.25), (0.55, 0.3, 0.1)), "surface"),
}

# Furniture per room type: (category, probability, count range). Large targets (Bed, Sofa, Chair,
# Toilet) are furniture too and come first so that they get wall space.
ROOM_FURNITURE: dict[str, tuple[tuple[str, float, tuple[int, int]], ...]] = {
    "kitchen": (
        ("Counter", 1.0, (1, 2)),
        ("Fridge", 0.9, (1, 1)),
        ("DiningTable", 0.5, (1, 1)),
        ("Chair", 0.7, (1, 2)),
        ("GarbageCan", 0.6, (1, 1)),
        ("Shelf", 0.15, (1, 1)),
    ),
    "living_room": (
        ("Sofa", 0.95, (1, 1)),
        ("TVStand", 0.85, (1, 1)),
        ("CoffeeTable", 0.6, (1, 1)),
        ("Shelf", 0.5, (1, 1)),
        ("HousePlant", 0.6, (1, 2)),
        ("Chair", 0.3, (1, 1)),
        ("GarbageCan", 0.15, (1, 1)),
    ),
    "bedroom": (
        ("Bed", 1.0, (1, 1)),
        ("Desk", 0.5, (1, 1)),
        ("Chair", 0.6, (1, 1)),
        ("Dresser", 0.6, (1, 1)),
        ("HousePlant", 0.25, (1, 1)),
        ("GarbageCan", 0.2, (1, 1)),
        ("Shelf", 0.15, (1, 1)),
    ),
    "bathroom": (
        ("Toilet", 1.0, (1, 1)),
        ("SinkCounter", 0.95, (1, 1)),
        ("GarbageCan", 0.5, (1, 1)),
        ("HousePlant", 0.1, (1, 1)),
    ),
}

# Small targets per room type: (category, probability, count range). Every small category may also
# appear in any other room with OTHER_ROOM_PROBABILITY, so the priors are strong but not absolute.
ROOM_SMALL_OBJECTS: dict[str, tuple[tuple[str, float, tuple[int, int]], ...]] = {
    "kitchen": (("Apple", 0.85, (1, 2)), ("Bowl", 0.75, (1, 2)), ("Mug", 0.75, (1, 2)), ("SprayBottle", 0.45, (1, 1))),
    "living_room": (("Laptop", 0.5, (1, 1)), ("Vase", 0.65, (1, 2)), ("Television", 0.85, (1, 1))),
    "bedroom": (
        ("AlarmClock", 0.8, (1, 1)),
        ("Laptop", 0.5, (1, 1)),
        ("BaseballBat", 0.4, (1, 1)),
        ("BasketBall", 0.45, (1, 1)),
    ),
    "bathroom": (("SprayBottle", 0.6, (1, 1)),),
}
OTHER_ROOM_PROBABILITY = 0.06

# Clutter per room type (presets with ``clutter``): (category, count range), on receptacle tops only.
ROOM_CLUTTER: dict[str, tuple[tuple[str, tuple[int, int]], ...]] = {
    "kitchen": (("Plate", (2, 4)), ("Cup", (2, 4)), ("Bottle", (1, 3)), ("Box", (0, 2))),
    "living_room": (("Book", (2, 5)), ("Candle", (1, 3)), ("Box", (1, 2)), ("Cup", (0, 2))),
    "bedroom": (("Book", (2, 5)), ("Box", (1, 2)), ("Candle", (0, 2)), ("Cup", (0, 1))),
    "bathroom": (("Bottle", (1, 3)), ("Candle", (0, 2))),
}

# Floor and wall colour palettes by room type (one drawn per room).
FLOOR_COLORS: dict[str, tuple[tuple[float, float, float], ...]] = {
    "kitchen": ((0.78, 0.76, 0.70), (0.55, 0.55, 0.58), (0.82, 0.78, 0.66)),
    "living_room": ((0.55, 0.40, 0.26), (0.66, 0.52, 0.36), (0.45, 0.34, 0.25)),
    "bedroom": ((0.62, 0.50, 0.40), (0.70, 0.64, 0.58), (0.50, 0.42, 0.45)),
    "bathroom": ((0.86, 0.88, 0.90), (0.70, 0.78, 0.82), (0.80, 0.80, 0.76)),
}
WALL_COLORS: tuple[tuple[float, float, float], ...] = (
    (0.92, 0.90, 0.85),
    (0.85, 0.88, 0.92),
    (0.88, 0.84, 0.78),
    (0.80, 0.86, 0.80),
    (0.93, 0.86, 0.86),
    (0.78, 0.78, 0.80),
    (0.95, 0.93, 0.80),
)


def check_categories(names, allowed=None) -> None:
    """Raise ValueError naming any category that is unknown (or not in ``allowed``)."""
    allowed = set(CATEGORIES) if allowed is None else set(allowed)
    bad = [n for n in names if n not in allowed]
    if bad:
        raise ValueError(f"unknown object categor{'y' if len(bad) == 1 else 'ies'} {bad}; known: {sorted(allowed)}")
