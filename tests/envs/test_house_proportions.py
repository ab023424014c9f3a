"""Houses of ProcTHOR-like proportions: the release's safety threshold (55 unreachable cells of the
13x13 window) fires at no more than 35 % of reachable positions in every preset; rooms, doors and
clear floor stay in the ranges the generator promises."""

import numpy as np
import pytest

from pbrl.envs.houses import generate_house, get_preset
from pbrl.envs.tasks.objectives import ObjectiveConfig, safety_offsets

HOUSES, POSITIONS = 12, 100  # per preset; benchmarks/house_proportions.py measures 40 houses, 4000 positions


def unreachable_in_window(grid, xy: np.ndarray) -> np.ndarray:
    """As NavigationTask.unreachable_in_window: the task's own window offsets, cells looked up at
    floor(xy / res), cells beyond the house unreachable."""
    off = safety_offsets(ObjectiveConfig(), "cpu").numpy().astype(np.float64)
    pts = xy[:, None, :] + off[None]
    r = np.floor(pts[..., 1] / grid.resolution).astype(np.int64)
    c = np.floor(pts[..., 0] / grid.resolution).astype(np.int64)
    inside = (r >= 0) & (r < grid.shape[0]) & (c >= 0) & (c < grid.shape[1])
    reach = np.zeros(r.shape, bool)
    reach[inside] = grid.reachable[r[inside], c[inside]]
    return (~reach).sum(-1)


def test_window_count_matches_hand_count():
    # an empty 4 m x 4 m box (walls 0.05 m): at the centre the window spans +/-1.5 m and stays inside;
    # next to the west wall, the six columns west of the agent are beyond the wall or in its clearance
    from pbrl.envs.houses.house import House, Room, Wall

    walls = [
        Wall(0, 0, 0, 4, 0.05, 0, 2.5, (1, 1, 1)),
        Wall(0, 0, 3.95, 4, 4, 0, 2.5, (1, 1, 1)),
        Wall(0, 0, 0, 0.05, 4, 0, 2.5, (1, 1, 1)),
        Wall(0, 3.95, 0, 4, 4, 0, 2.5, (1, 1, 1)),
    ]
    h = House(0, "procthor", 4.0, 4.0, [Room(0, "living_room", 0, 0, 4, 4, (1, 1, 1), (1, 1, 1))], walls, [], [], [])
    c = unreachable_in_window(h.grid, np.array([[2.025, 2.025], [0.275, 2.025]]))
    assert c[0] == 0
    assert c[1] == 6 * 13


@pytest.mark.parametrize("preset", ["procthor", "robothor", "small"])
def test_release_safety_threshold_fires_at_most_35_percent(preset):
    p = get_preset(preset)
    threshold = ObjectiveConfig().safety_threshold
    assert threshold == 55
    seeds = list(p.seeds("val"))[:HOUSES]
    fired = []
    for s in seeds:
        g = generate_house(s, preset).grid
        cells = np.argwhere(g.reachable)
        xy = g.cell_to_world(cells[:: max(len(cells) // POSITIONS, 1)][:POSITIONS])  # evenly over the house
        fired.append(unreachable_in_window(g, xy) > threshold)
    frac = float(np.concatenate(fired).mean())
    print(f"{preset}: safety threshold {threshold} fires at {frac:.3f} of {HOUSES * POSITIONS} reachable positions")
    assert frac <= 0.35, frac


@pytest.mark.parametrize("preset", ["procthor", "robothor", "small"])
def test_rooms_doors_and_clear_floor(preset):
    p = get_preset(preset)
    clear = []
    for s in list(p.seeds("val"))[:HOUSES]:
        h = generate_house(s, preset)
        for r in h.rooms:
            short, long_ = sorted((r.x1 - r.x0, r.y1 - r.y0))
            assert short >= (2.0 if r.room_type == "bathroom" else 3.5) - 1e-6, (s, r)
            assert (
                long_ <= (4.0 if r.room_type == "bathroom" else 8.5 if r.room_type == "living_room" else 6.5) + 1e-6
            ), (s, r)
        assert all(d.width >= 0.9 - 1e-6 for d in h.doors), s
        if p.area is not None:
            assert p.area[0] - 3 <= h.width * h.depth <= p.area[1] + 3, (s, h.width * h.depth)  # snapped to 0.25 m
        clear.append(h.grid.reachable.sum() * h.grid.resolution**2 / (h.width * h.depth))
    assert np.mean(clear) >= 0.7, clear
