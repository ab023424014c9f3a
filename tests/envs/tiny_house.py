"""A hand-built house whose quantities are computed by hand in tests/envs/test_tiny_house.py.

One 4 m x 3 m living room (walls 0.05 m thick on the inside of its edges) and one BasketBall
(the only target instance) on the floor at x in [3.48, 3.72], y in [1.38, 1.62].
"""

from pbrl.envs.houses.house import House, ObjectInstance, Room, Wall


def make_tiny_house() -> House:
    t, h = 0.05, 2.5
    col = (0.9, 0.9, 0.9)
    walls = [
        Wall(0, 0.0, 0.0, 4.0, t, 0.0, h, col),
        Wall(0, 0.0, 3.0 - t, 4.0, 3.0, 0.0, h, col),
        Wall(0, 0.0, 0.0, t, 3.0, 0.0, h, col),
        Wall(0, 4.0 - t, 0.0, 4.0, 3.0, 0.0, h, col),
    ]
    ball = ObjectInstance(0, "BasketBall", 0, (3.6, 1.5, 0.0), 0.0, (0.24, 0.24, 0.24), (0.95, 0.45, 0.05))
    return House(
        seed=0,
        preset="procthor",
        width=4.0,
        depth=3.0,
        rooms=[Room(0, "living_room", 0.0, 0.0, 4.0, 3.0, (0.6, 0.5, 0.4), col)],
        walls=walls,
        doors=[],
        objects=[ball],
        target_categories=["BasketBall"],
        lights=[{"type": "point", "position": [2.0, 1.5, 2.3], "color": [0.9, 0.9, 0.9]}],
    )
