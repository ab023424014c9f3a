"""The process-wide house and distance-field caches: what they share, and what they must not."""

import dataclasses

import numpy as np

from pbrl.envs.grid_env import HouseCache
from pbrl.envs.houses.generator import generate_house
from pbrl.envs.houses.presets import get_preset
from pbrl.envs.tasks.house_tensors import DistanceFieldCache


def test_house_caches_of_one_preset_share_the_generated_house():
    small = get_preset("small")
    first, second = HouseCache(small, max_items=4), HouseCache(small, max_items=4)
    house = first.get(7)
    assert second.get(7) is house  # generated once for the process
    fresh = generate_house(7, small)  # ... and the same house a fresh generation gives
    assert [o.id for o in fresh.objects] == [o.id for o in house.objects]
    assert np.array_equal(fresh.grid.reachable, house.grid.reachable)
    # another preset (here: the same name, other room counts) is another house
    other = dataclasses.replace(small, num_rooms=(1, 1))
    assert HouseCache(other, max_items=4).get(7) is not house


def test_distance_fields_are_shared_and_never_served_for_another_house():
    small = get_preset("small")
    house = HouseCache(small).get(3)
    category = next(iter({o.category for o in house.objects if o.category in small.target_categories}))
    a, b = DistanceFieldCache(), DistanceFieldCache()
    field, starts = a.to_category_with_starts(house, category, 1.0)
    assert b.to_category_with_starts(house, category, 1.0)[0] is field  # computed once for the process
    # an equal key for another house object (an id reused after the first was freed) is recomputed
    twin = generate_house(3, small)
    key = (house.preset, house.seed, id(twin), "cat", category, 1.0)
    DistanceFieldCache.shared[key] = (house, (np.zeros(1), np.zeros((0, 2), np.int64)))
    recomputed, _ = b.to_category_with_starts(twin, category, 1.0)
    assert recomputed.shape == field.shape and np.array_equal(recomputed, field)
