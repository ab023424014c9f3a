"""The procedural generator: determinism, JSON round trip, connectivity and valid targets."""

import numpy as np
import pytest

from pbrl.envs.houses import House, generate_house, get_preset, visible_goal_cells
from pbrl.envs.houses.grid import NavigationGrid, free_space


def test_same_seed_same_house():
    a, b = generate_house(17, "procthor"), generate_house(17, "procthor")
    assert a.to_dict() == b.to_dict()
    assert np.array_equal(a.grid.reachable, b.grid.reachable)
    assert generate_house(18, "procthor").to_dict() != a.to_dict()


def test_json_round_trip(tmp_path):
    h = generate_house(3, "robothor")
    path = tmp_path / "h.json"
    h.to_json(path)
    back = House.from_json(path)
    assert back.to_dict() == h.to_dict()
    assert np.array_equal(back.grid.reachable, h.grid.reachable)


def test_json_missing_field_is_named():
    d = generate_house(3, "small").to_dict()
    del d["objects"][0]["category"]
    with pytest.raises(ValueError, match=r"objects\[0\] is missing field\(s\) \['category'\]"):
        House.from_dict(d)
    d = generate_house(3, "small").to_dict()
    del d["rooms"]
    with pytest.raises(ValueError, match="missing field.*rooms"):
        House.from_dict(d)
    with pytest.raises(ValueError, match="does not parse"):
        House.from_json("{not json")


def test_unknown_preset_and_split():
    with pytest.raises(ValueError, match="unknown house preset 'nope'"):
        generate_house(0, "nope")
    with pytest.raises(ValueError, match="no split 'test'"):
        get_preset("robothor").seeds("test")


def test_splits_are_disjoint_and_sized():
    p = get_preset("procthor")
    tr, va, te = set(p.seeds("train")), set(p.seeds("val")), set(p.seeds("test"))
    assert len(tr) == 10_000 and not (tr & va) and not (tr & te) and not (va & te)
    r = get_preset("robothor")
    assert len(r.seeds("train")) == 60 and len(r.seeds("val")) == 15


def test_geodesic_distance_around_a_wall():
    # 5 x 7 free cells with a wall in column 3 except the bottom row: from (0, 0) to (0, 6) the path
    # goes down 4 rows, across and up again. Octile: 4 straight + ... computed by hand below.
    reach = np.ones((5, 7), bool)
    reach[:4, 3] = False
    g = NavigationGrid(1.0, ~reach, (~reach).astype(np.float32), reach, 0.0)
    src = np.zeros_like(reach)
    src[0, 0] = True
    d = g.distance_field(src)
    # (0,0) -diag-> (1,1) -diag-> (2,2), down to (4,2) (2), along to (4,4) (2; diagonals next to the
    # wall would cut its corner), up to (3,4) (1), -diag-> (2,5) -diag-> (1,6), up to (0,6) (1):
    # 6 straight + 4 diagonal steps
    assert d[0, 6] == pytest.approx(6 + 4 * np.sqrt(2), abs=1e-5)
    assert d[0, 2] == pytest.approx(2.0)
    assert np.isinf(d[0, 3])


def test_free_space_keeps_largest_region():
    occ = np.zeros((20, 20), bool)
    occ[:, 10] = True  # a wall splits the grid; the right side is larger
    occ[:, :3] = True
    reach = free_space(occ, 0.1, 0.05)
    assert reach[:, 11:].any() and not reach[:, :10].any()


@pytest.mark.parametrize("preset", ["procthor", "robothor"])
def test_200_seeds_connected_and_targets_valid(preset):
    p = get_preset(preset)
    seeds = (
        list(p.seeds("train"))[:100] + list(p.seeds("val"))[:100]
        if preset == "procthor"
        else [s for split in ("train", "val") for s in p.seeds(split)]
    )
    seeds = (seeds * 3)[:200] if len(seeds) < 200 else seeds
    for s in sorted(set(seeds)):
        h = generate_house(s, preset)
        g = h.grid
        n = len(h.rooms)
        assert p.num_rooms[0] <= n <= p.num_rooms[1]
        for r in h.rooms:  # every room has reachable floor (reachable = one connected region)
            sub = g.reachable[
                int(r.y0 / g.resolution) : int(r.y1 / g.resolution), int(r.x0 / g.resolution) : int(r.x1 / g.resolution)
            ]
            assert sub.any(), (s, r)
        for d in h.doors:
            assert g.is_reachable(np.array([d.x, d.y])), (s, d)
        assert len(h.doors) >= n - 1
        assert h.targets(), s
        for o in h.targets():
            assert o.category in p.target_categories
            assert visible_goal_cells(h, o).any(), (s, o)


def test_clutter_preset_adds_objects_on_receptacles_only():
    """``small_clutter``: the ``small`` house of the same seed (rooms, furniture, targets, reachable
    cells), then non-target objects on receptacle tops."""
    from pbrl.envs.houses.categories import CATEGORIES, PROCTHOR_TARGETS
    from pbrl.envs.houses.scene_builder import object_parts

    plain, clutter = generate_house(1_000_003, "small"), generate_house(1_000_003, "small_clutter")
    n = len(plain.objects)
    assert [(o.category, o.position) for o in clutter.objects[:n]] == [(o.category, o.position) for o in plain.objects]
    assert np.array_equal(plain.grid.reachable, clutter.grid.reachable)
    extra = clutter.objects[n:]
    assert len(extra) >= 3
    by_id = {o.id: o for o in clutter.objects}
    for o in extra:
        assert o.category not in PROCTHOR_TARGETS and o.parent is not None
        assert CATEGORIES[by_id[o.parent].category].receptacle
        assert object_parts(o)  # drawable in SAPIEN


def test_shortcut_preset_adds_a_passable_narrow_door_near_a_corner_beside_doors():
    """``small_shortcuts``: beside a door, a 0.6 m one at the far end of the same wall, at least 1 m
    beyond it, that the agent can pass."""
    from pbrl.envs.houses.generator import DOOR_MARGIN, _shared_interval

    found = 0
    for seed in range(1_000_000, 1_000_012):
        house = generate_house(seed, "small_shortcuts")
        narrow = [d for d in house.doors if d.width == 0.6]
        for d in narrow:
            found += 1
            axis, _, lo, hi = _shared_interval(house.rooms[d.room_a], house.rooms[d.room_b])
            at = d.x if axis == "x" else d.y
            assert min(at - lo, hi - at) == pytest.approx(DOOR_MARGIN + 0.3, abs=1e-3)  # hard by the corner
            twins = [e for e in house.doors if e.width != 0.6 and {e.room_a, e.room_b} == {d.room_a, d.room_b}]
            assert any(abs(at - (e.x if axis == "x" else e.y)) >= (e.width + 0.6) / 2 + 1.0 for e in twins)
            assert house.grid.is_reachable(np.array([d.x, d.y])), (seed, d)
        assert len(narrow) <= len(house.doors) - len(narrow)
    assert found >= 3
