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


def test_cache_state_hands_houses_and_fields_to_another_process(monkeypatch):
    """``cache_state`` → pickle → ``load_cache_state`` (the demo's side-by-side runs): the other process
    finds each house and its fields, keyed by its own copies, and generates nothing."""
    import pickle

    import pbrl.envs.grid_env as grid_env

    small = get_preset("small")
    house = HouseCache(small).get(5)
    category = next(iter({o.category for o in house.objects if o.category in small.target_categories}))
    field, _ = DistanceFieldCache().to_category_with_starts(house, category, 1.0)
    payload = pickle.dumps(grid_env.cache_state())  # what spawn sends
    monkeypatch.setattr(HouseCache, "shared", type(HouseCache.shared)())  # a fresh process's empty caches
    monkeypatch.setattr(DistanceFieldCache, "shared", {})
    grid_env.load_cache_state(pickle.loads(payload))

    def no_generation(*args, **kwargs):
        raise AssertionError("generated again")

    monkeypatch.setattr(grid_env, "generate_house", no_generation)
    copy = HouseCache(small).get(5)
    assert copy is not house and [o.id for o in copy.objects] == [o.id for o in house.objects]
    monkeypatch.setattr(copy.grid, "distance_field", no_generation)
    got, _ = DistanceFieldCache().to_category_with_starts(copy, category, 1.0)
    assert np.array_equal(got, field)
