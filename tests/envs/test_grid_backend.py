"""The render-free grid backend against the SAPIEN env: the same rules give the same episode.

Same house, goal, start and action sequence → identical poses, collisions and time / path / house /
safety sub-rewards at every step; object exploration (the one objective that reads visibility,
geometric here, segmentation there) agrees within 10 % over the episode. Plus: batched envs change
houses independently, the same seed gives the same rollout, bad config is refused.
"""

import gymnasium as gym
import numpy as np
import pytest
import torch

import pbrl.envs  # noqa: F401  (registers the tasks)
from pbrl.envs.grid_env import GridNavigationEnv
from pbrl.envs.houses.generator import generate_house
from pbrl.envs.torchrl_env import make_env

HOUSES = (3, 17, 42, 101, 250, 777, 1234, 4321)


def _episode_start(seed: int, task: str):
    """A start pose and goal that both backends are told to use."""
    house = generate_house(seed, "small")
    rng = np.random.default_rng(seed)
    cells = np.argwhere(house.grid.reachable)
    start = house.grid.cell_to_world(cells[rng.integers(len(cells))])
    opts = {"house_seed": seed, "start_position": start.tolist(), "start_heading": int(rng.integers(12))}
    if task == "objectnav":
        opts["goal_category"] = house.present_target_categories()[0]
    return opts


@pytest.mark.parametrize("task,env_id", [("objectnav", "PBRL-ObjectNav-v0"), ("fleenav", "PBRL-FleeNav-v0")])
def test_same_actions_same_episode_as_sapien(task, env_id):
    sapien_env = gym.make(env_id, house_preset="small", obs_mode="rgb+state", resolution=64, max_steps=500).unwrapped
    grid = GridNavigationEnv(task, 1, house_preset="small", max_steps=500, seed=0)
    names = sapien_env.OBJECTIVES
    exact = [k for k, name in enumerate(names) if name != "object_exploration"]
    sums = {"sapien": 0.0, "grid": 0.0}
    for seed in HOUSES:
        opts = _episode_start(seed, task)
        sapien_env.reset(seed=0, options=dict(opts))
        grid.reset(options=dict(opts))
        assert torch.allclose(sapien_env.rules.pos, grid.rules.pos)
        rng = np.random.default_rng(seed)
        for t, a in enumerate(rng.choice([0, 0, 0, 1, 2, 4, 5], size=150)):  # no Done: a full-length episode
            _, _, _, _, info = sapien_env.step(np.array([a]))
            td = grid.step(grid.rand_action().set("action", torch.tensor([int(a)])))["next"]
            where = f"house {seed} step {t}"
            assert torch.allclose(sapien_env.rules.pos, grid.rules.pos), f"pose differs at {where}"
            assert torch.equal(sapien_env.rules.heading_idx, grid.rules.heading_idx), where
            assert torch.equal(sapien_env.rules.horizon, grid.rules.horizon), where
            assert int(info["collisions"][0]) == int(td["collisions"][0, 0]), f"collisions differ at {where}"
            s, g = info["sub_rewards"][0], td["sub_rewards"][0]
            assert torch.allclose(s[exact], g[exact], atol=1e-6), (
                f"{where}: {dict(zip(names, s.tolist()))} vs {g.tolist()}"
            )
            if "object_exploration" in names:
                k = names.index("object_exploration")
                sums["sapien"] += float(s[k])
                sums["grid"] += float(g[k])
    if "object_exploration" in names:  # visibility differs by method: sums over the episodes within 10 %
        print(f"object exploration, summed over {len(HOUSES)} episodes: {sums}")
        assert sums["sapien"] > 0
        assert abs(sums["sapien"] - sums["grid"]) <= 0.1 * sums["sapien"], sums
    sapien_env.close()


def test_batched_envs_change_houses_independently_and_reproducibly():
    def run():
        env = make_env(
            {
                "task": "objectnav",
                "backend": "grid",
                "obs_mode": "state",
                "num_envs": 8,
                "max_steps": 30,
                "house": {"preset": "small", "pool": 20, "change_every": 2},
                "seed": 5,
            }
        )
        td = env.reset()
        g = torch.Generator().manual_seed(0)
        houses, states = [], []
        for _ in range(90):
            td["action"] = torch.randint(0, 6, (8,), generator=g)
            out, td = env.step_and_maybe_reset(td)
            states.append(out["next", "state"].clone())
            houses.append(tuple(h.seed for h in env.base_env.rules.houses))
        return houses, torch.stack(states)

    h1, s1 = run()
    h2, s2 = run()
    assert h1 == h2 and torch.equal(s1, s2)  # same seed, same rollout
    changes = [sum(a != b for a, b in zip(x, y)) for x, y in zip(h1, h1[1:])]
    assert max(changes) < 8 and sum(changes) > 8  # houses change, not all envs at once


def test_a_step_of_only_some_envs_gives_those_envs_the_full_steps_output():
    """TorchRL's rollout(break_when_all_done=True) steps only the envs in "_step": the backend then
    computes visibility and the state of only those envs; their outputs equal a full step's."""
    cfg = {
        "task": "objectnav",
        "backend": "grid",
        "obs_mode": "state",
        "num_envs": 6,
        "max_steps": 40,
        "house": {"preset": "small", "pool": 6},
        "seed": 3,
    }
    full, part = make_env(cfg), make_env(cfg)
    tf, tp = full.reset(), part.reset()
    g = torch.Generator().manual_seed(1)
    active = torch.tensor([True, False, True, True, False, True])
    for t in range(25):
        a = torch.randint(0, 3, (6,), generator=g)  # moves and turns only: no episode ends
        of = full.step(tf.set("action", a))["next"]
        op = part.step(tp.set("action", a).set("_step", active))["next"]
        for key in ("state", "sub_rewards", "task_reward", "pose"):
            assert torch.equal(of[key][active], op[key][active]), f"{key} at step {t}"
        assert op["done"][~active].all()  # the others are finished: done, not read
        tf, tp = of, op


def test_per_pose_cache_follows_every_change_of_pose_and_house():
    """``at_agent`` / ``agent_box_distance`` are computed once per pose; they must follow a move, an
    in-place write of ``pos`` and a house change exactly as the uncached lookups do."""
    env = GridNavigationEnv(
        "objectnav", 4, house_preset="small", house_pool=6, house_change_every=1, max_steps=40, seed=3
    )
    r = env.rules

    def check():
        inf = float("inf")
        assert torch.equal(r.at_agent(r.goal_field, inf), r.ht.lookup(r.goal_field, r.pos[:, None], inf)[:, 0])
        assert torch.equal(r.agent_box_distance(), r.ht.box_distance(r.pos))

    td = env.reset()
    g = torch.Generator().manual_seed(0)
    for step in range(60):
        check()
        if step % 7 == 3:  # an in-place write, as tests and benchmarks do
            r.pos[:] = r.pos + 0.1
            check()
            r.pos[:] = r.pos - 0.1
        td["action"] = torch.tensor([0, 0, 1, 4])[torch.randint(0, 4, (4,), generator=g)]
        _, td = env.step_and_maybe_reset(td)  # moves, and episodes that end change house
    check()


def test_grid_backend_bad_config():
    with pytest.raises(ValueError, match="obs_mode=state"):
        make_env({"task": "objectnav", "backend": "grid", "obs_mode": "rgb"})
    with pytest.raises(ValueError, match="unknown env backend"):
        make_env({"task": "objectnav", "backend": "unity", "obs_mode": "state"})
    with pytest.raises(ValueError, match="house.pool"):
        make_env({"task": "objectnav", "backend": "sapien", "obs_mode": "state", "house": {"pool": 5}})


@pytest.mark.parametrize(
    "cfg",
    [
        {"task": "objectnav", "backend": "grid", "obs_mode": "state", "house": {"preset": "small"}},
        {"task": "fleenav", "backend": "grid", "obs_mode": "state", "house": {"preset": "small"}},
        {"task": "objectnav", "backend": "grid", "house": {"preset": "small"}, "objectives": {"object_potential": 0.5}},
        {"task": "objectnav", "backend": "grid", "house": {"preset": "small"}, "objectives": {"safety_potential": 1.0}},
        {"task": "objectnav", "obs_mode": "rgb+state", "resolution": 32, "house": {"preset": "small"}},
    ],
)
def test_specs_from_the_config_match_the_env(cfg):
    from pbrl.envs.torchrl_env import navigation_specs

    obs, action, objectives = navigation_specs(cfg)
    env = make_env({**cfg, "num_envs": 1})
    assert objectives == tuple(env.base_env.objectives)
    real = env.observation_spec
    assert set(obs.keys()) == set(real.keys())
    for k in obs.keys():
        assert obs[k].shape == real[k].shape and obs[k].dtype == real[k].dtype, k
    assert action.shape == env.action_spec.shape
    env.close()


def test_load_policy_builds_no_env(tmp_path, monkeypatch):
    """Rebuilding a policy from its config reads sizes from the config: no SAPIEN scene, no grid env."""
    from pbrl.envs.tasks.navigation import HouseNavigationEnv
    from pbrl.training.env_factory import build_actor_critic

    def refuse(*a, **k):
        raise AssertionError("an env was built to read specs")

    monkeypatch.setattr(HouseNavigationEnv, "__init__", refuse)
    monkeypatch.setattr(GridNavigationEnv, "__init__", refuse)
    model, objectives = build_actor_critic(
        {
            "env": {"task": "objectnav", "obs_mode": "rgb", "resolution": 64},
            "model": {"visual_encoder": {"name": "small_cnn"}},
        }
    )
    assert len(objectives) == 5 and model.config["resolved"]["num_goals"] == 16


@pytest.mark.parametrize("counted", ["targets", "all"])
def test_object_exploration_counts_targets_or_every_object(counted):
    """``objectives.object_exploration_objects``: n_total is the house's target instances or all its
    objects, and an episode's object-exploration sum is 4 · (counted objects seen − seen at the start) / n_total."""
    env = make_env(
        {
            "task": "objectnav",
            "backend": "grid",
            "num_envs": 4,
            "max_steps": 60,
            "house": {"preset": "small_clutter", "split": "val"},
            "objectives": {"object_exploration_objects": counted},
            "reward_weights": {"mode": "none"},
            "seed": 2,
        }
    )
    td = env.reset()
    r = env.rules  # reward_weights none: the grid env itself
    mask = r.explored_objects()
    n = [len(h.objects) if counted == "all" else len(h.targets()) for h in r.houses]
    assert r.n_explored_objects.tolist() == n
    seen0, total = (r.seen & mask).sum(-1), torch.zeros(4)
    g = torch.Generator().manual_seed(1)
    for _ in range(40):  # no Done: the episodes run on
        td["action"] = torch.tensor([0, 1, 2, 4, 5])[torch.randint(0, 5, (4,), generator=g)]
        td = env.step(td)
        total += td["next", "sub_rewards"][:, 3]
        td = td["next"]
    expected = 4.0 * ((r.seen & mask).sum(-1) - seen0).float() / torch.tensor(n, dtype=torch.float32)
    assert torch.allclose(total, expected, atol=1e-5)
    env.close()


def test_object_potential_is_the_unseen_instances_share_within_its_radius():
    """``objectives.object_potential`` κ: the env emits Φ = κ · 4/n_total · Σ_unseen max(0, 1 − d/R) in
    the object-exploration column (zeros elsewhere); without it there is no ``potential`` key."""
    base = {"task": "objectnav", "backend": "grid", "num_envs": 3, "max_steps": 60, "seed": 4}
    base |= {"house": {"preset": "small", "split": "val"}, "reward_weights": {"mode": "none"}}
    assert "potential" not in make_env(base).observation_spec.keys()
    with pytest.raises(ValueError, match="which FleeNav does not have"):
        make_env({**base, "task": "fleenav", "objectives": {"object_potential": 0.5}})
    env = make_env({**base, "objectives": {"object_potential": 0.5, "object_potential_radius": 2.0}})
    td = env.reset()
    r = env.rules
    g = torch.Generator().manual_seed(3)
    for _ in range(25):
        phi = td["potential"]
        d = r.ht.box_distance(r.pos)
        unseen = r.ht.is_target & ~r.seen
        share = ((1 - d / 2.0).clamp(min=0) * unseen).sum(-1)
        assert torch.allclose(phi[:, 3], 0.5 * 4.0 * share / r.n_explored_objects.float(), atol=1e-6)
        assert phi[:, [0, 1, 2, 4]].abs().max() == 0
        td["action"] = torch.tensor([0, 1, 2, 4, 5])[torch.randint(0, 5, (3,), generator=g)]
        td = env.step(td)["next"]
    env.close()


def test_geodesic_object_distance_is_the_walk_to_where_an_instance_is_seen():
    """``objectives.object_distance: geodesic``: per counted object, the distance from the agent's 0.25 m
    cell is the least geodesic distance (m) within that cell to the cells that see the object within 1 m
    (computed here from the house grid itself); the state's nearest-unseen entries follow it downhill."""
    from pbrl.envs.houses.generator import visible_goal_cells

    cfg = {"task": "objectnav", "backend": "grid", "num_envs": 2, "max_steps": 60, "seed": 1}
    cfg |= {"house": {"preset": "small", "split": "val"}, "reward_weights": {"mode": "none"}}
    env = make_env({**cfg, "objectives": {"object_distance": "geodesic", "object_potential": 1.0}})
    td = env.reset()
    r = env.rules
    g = torch.Generator().manual_seed(5)
    checked = 0
    for _ in range(12):
        d = r.object_distances()
        for i in range(2):
            house = r.houses[i]
            cell = (r.pos[i].flip(-1) / 0.25).floor().long().tolist()
            f = round(0.25 / house.grid.resolution)
            for j in torch.nonzero(r.ht.is_target[i]).flatten().tolist():
                field = house.grid.distance_field(visible_goal_cells(house, house.objects[j], 1.0))
                block = field[cell[0] * f : (cell[0] + 1) * f, cell[1] * f : (cell[1] + 1) * f]
                assert d[i, j, 0].item() == pytest.approx(float(block.min()), abs=1e-5)
                checked += 1
            assert torch.isinf(d[i, ~r.ht.is_target[i]]).all()  # only counted objects have a field
        unseen = r.ht.is_target & ~r.seen
        near = torch.where(unseen[..., None], d, torch.full_like(d, float("inf"))).min(1).values
        state_dn = td["state"][:, 6 + 3 + 1 + 2]  # after goal distance, goal direction, goal visible, direction
        assert torch.allclose(state_dn, torch.where(torch.isfinite(near[:, 0]), near[:, 0], 0.0) / 10, atol=1e-6)
        phi = (1 - d[..., 0] / 2.0).clamp(min=0) * unseen
        assert torch.allclose(td["potential"][:, 3], 4.0 * phi.sum(-1) / r.n_explored_objects.float(), atol=1e-5)
        td["action"] = torch.tensor([0, 1, 2, 4, 5])[torch.randint(0, 5, (2,), generator=g)]
        td = env.step(td)["next"]
    assert checked > 20
    env.close()


def test_visibility_model_is_chosen_by_config():
    """``env.occlusion_rays`` and ``env.round_parts`` reach the grid env's visibility: at the shelf
    pose of ``test_visibility_agreement`` the default model hides the apple and 2 x 2 rays per face
    see it; equal-area round parts shrink a sphere's box to 0.886 of its radius; bad values are refused."""
    from pbrl.envs.tasks.visibility import EQUAL_AREA_EXTENT

    opts = {"house_seed": 1000082, "goal_category": "Apple", "start_position": [3.217, 0.709], "start_heading": 6}
    base = {"task": "objectnav", "backend": "grid", "house": {"preset": "small"}, "reward_weights": {"mode": "none"}}
    seen = {}
    for rays in (1, 2):
        env = make_env({**base, "occlusion_rays": rays})
        env.reset(options=dict(opts))
        r = env.rules
        apple = [i for i, o in enumerate(r.houses[0].objects) if o.category == "Apple"][0]
        r.horizon[0] = 0.0  # level camera (episodes start looking 30 degrees down)
        seen[rays] = bool(env._visibility()[0, apple])
    assert seen == {1: False, 2: True}

    sizes = {}
    for parts in ("bbox", "equal_area"):
        env = make_env({**base, "round_parts": parts})
        env.reset(options=dict(opts))
        ht = env.rules.ht
        sizes[parts] = (ht.obj_part_hi - ht.obj_part_lo)[ht.obj_part_valid]
    assert sizes["bbox"].shape == sizes["equal_area"].shape
    ratio = sizes["equal_area"] / sizes["bbox"]
    assert torch.all(((ratio - 1).abs() < 1e-5) | ((ratio - EQUAL_AREA_EXTENT).abs() < 1e-5))
    assert torch.any((ratio - EQUAL_AREA_EXTENT).abs() < 1e-5)  # the house has round parts, and they shrank

    with pytest.raises(ValueError, match="occlusion_rays must be 1, 2 or 4"):
        make_env({**base, "occlusion_rays": 3})
    with pytest.raises(ValueError, match="round_parts must be one of"):
        make_env({**base, "round_parts": "disc"})
