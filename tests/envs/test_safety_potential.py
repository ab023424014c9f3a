"""``objectives.safety_potential``: the least safety penalty left on the way to the goal, per pose, as
the potential of safety's shaping (docs/training.md, session 34)."""

from types import SimpleNamespace

import numpy as np
import pytest
import torch

import pbrl.envs  # noqa: F401  (registers the tasks)
from pbrl.configs.objectives import ObjectiveConfig
from pbrl.envs.houses.grid import NavigationGrid
from pbrl.envs.tasks.house_tensors import safety_cost_field, unreachable_window_counts
from pbrl.envs.torchrl_env import make_env


def _corridor(length: int) -> SimpleNamespace:
    """A one-cell-wide corridor of 0.25 m cells along +x (columns), with no objects."""
    reachable = np.ones((1, length), bool)
    grid = NavigationGrid(0.25, ~reachable, np.zeros((1, length), np.float32), reachable, 0.1)
    return SimpleNamespace(grid=grid, targets=lambda category=None: [])


def test_safety_cost_in_a_corridor_is_the_hand_sum_of_its_steps_penalties():
    """3x3 window, penalty 0.01 per unreachable point above 5: a corridor cell sees 6 unreachable points
    (the rows beside it lie beyond the house), its two end cells 7. From the west end to the east end:
    facing east, 5 moves (four cells of 0.06 and the end's 0.07); facing north, one turn (paid at the
    start, 0.07) first; facing west, two."""
    cfg = ObjectiveConfig(safety_scale=0.01, safety_threshold=5, safety_window=3, safety_cell=0.25)
    house = _corridor(6)
    counts = unreachable_window_counts(house.grid.reachable, 0.25, cfg)
    assert counts.tolist() == [[7, 6, 6, 6, 6, 7]]
    goal = np.zeros((1, 6), bool)
    goal[0, 5] = True
    cost = safety_cost_field(house, "Mug", goal, cfg, step_size=0.25, rotate_deg=90.0)
    assert cost.shape == (4, 1, 6)
    moves = 4 * 0.06 + 0.07
    eps = 1e-6  # per step
    np.testing.assert_allclose(cost[0, 0, 0], moves + 5 * eps, atol=1e-9)  # east
    np.testing.assert_allclose(cost[1, 0, 0], 0.07 + moves + 6 * eps, atol=1e-9)  # north: a turn first
    np.testing.assert_allclose(cost[2, 0, 0], 2 * 0.07 + moves + 7 * eps, atol=1e-9)  # west: two turns
    np.testing.assert_allclose(cost[:, 0, 5], 0.0)  # at the goal
    np.testing.assert_allclose(cost[0, 0, 4], 0.07 + eps, atol=1e-9)  # one move into the end cell


def test_window_counts_are_the_envs_count_at_cell_centres():
    env = make_env({"task": "objectnav", "backend": "grid", "num_envs": 2, "seed": 1, "house": {"preset": "small"}})
    env.reset()
    base = env.base_env
    r = base.rules
    for i in range(2):
        grid = base._house_of[i].grid
        counts = unreachable_window_counts(grid.reachable, grid.resolution, r.obj_cfg)
        cells = np.argwhere(grid.reachable)[::37]
        xy = torch.tensor((cells[:, ::-1] + 0.5) * grid.resolution, dtype=torch.float32)
        pts = xy[:, None] + r._safety_offsets[None]
        envs = torch.full((len(cells),), i, dtype=torch.long)
        in_env = (~r.ht.lookup(r.ht.reachable, pts, False, envs)).sum(-1).numpy()
        assert (in_env == counts[cells[:, 0], cells[:, 1]]).all()
    env.close()


def test_env_emits_minus_kappa_times_the_cost_at_the_agents_pose():
    base = {"task": "objectnav", "backend": "grid", "num_envs": 3, "max_steps": 40, "seed": 2}
    base |= {"house": {"preset": "small", "split": "val"}, "reward_weights": {"mode": "none"}}
    with pytest.raises(ValueError, match="objectives.safety_potential shapes safety on the way to a goal"):
        make_env({**base, "task": "fleenav", "objectives": {"safety_potential": 1.0}})
    for bad in (-1.0, float("nan")):
        with pytest.raises(ValueError, match="objectives.safety_potential must be a finite number >= 0"):
            make_env({**base, "objectives": {"safety_potential": bad}})
    env = make_env({**base, "objectives": {"safety_potential": 2.0}})
    td = env.reset()
    grid_env = getattr(env, "base_env", env)
    r = grid_env.rules
    k = r.OBJECTIVES.index("safety")
    g = torch.Generator().manual_seed(5)
    checked = 0
    for _ in range(20):
        for i in range(3):
            house = grid_env._house_of[i]
            category = r.target_categories[int(r.goal[i])]
            cost = r.field_cache.to_category_safety_cost(
                house, category, r.success_distance, r.obj_cfg, r.step_size, r.rotate_deg
            )
            row, col = np.floor(r.pos[i].numpy()[::-1] / house.grid.resolution).astype(int)
            c = cost[int(r.heading_idx[i]), row, col]
            expect = -2.0 * c if np.isfinite(c) else 0.0
            assert td["potential"][i, k].item() == pytest.approx(expect, abs=1e-5)
            checked += 1
        assert td["potential"][:, [j for j in range(5) if j != k]].abs().max() == 0
        td["action"] = torch.tensor([0, 1, 2])[torch.randint(0, 3, (3,), generator=g)]
        td = env.step(td)["next"]
        if td["done"].any():
            break
    assert checked >= 3
    env.close()
