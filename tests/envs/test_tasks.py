"""Both tasks through gymnasium: check_env, determinism, FleeNav rules, bad input."""

import gymnasium as gym
import numpy as np
import pytest
import torch
from gymnasium.utils.env_checker import check_env

import pbrl.envs  # noqa: F401  (registers the tasks)
from pbrl.envs import FLEENAV_OBJECTIVES, OBJECTNAV_OBJECTIVES
from pbrl.envs.gym_wrapper import make_gym_env
from pbrl.envs.scripted import GreedyGeodesicAgent


@pytest.mark.parametrize("task", ["objectnav", "fleenav"])
def test_gymnasium_check_env(task):
    env = make_gym_env(task, obs_mode="rgb+state", house_preset="small")
    check_env(env, skip_render_check=True)
    env.close()


def _random_walk(env, first_obs, steps: int):
    """Observations and sub-rewards [t, K] of ``steps`` seeded random actions (to the episode's end)."""
    seq, subs, rng = [first_obs], [], np.random.default_rng(0)
    for _ in range(steps):
        obs, _, term, trunc, info = env.step(int(rng.choice([0, 0, 1, 2, 4, 5])))
        seq.append(obs)
        subs.append(info["sub_rewards"])
        if term.any() or trunc.any():
            break
    return seq, torch.cat(subs)


def _assert_same_observations(s1, s2):
    assert len(s1) == len(s2)
    for a, b in zip(s1, s2):
        assert a.keys() == b.keys()
        for key in a:
            assert torch.equal(a[key], b[key]), key


@pytest.mark.parametrize("task,k", [("PBRL-ObjectNav-v0", 5), ("PBRL-FleeNav-v0", 3)])
def test_same_seed_same_rollout(task, k):
    runs = []
    for _ in range(2):
        env = gym.make(task, house_preset="small", obs_mode="rgb+state").unwrapped
        obs, _ = env.reset(seed=11)
        seq, subs = _random_walk(env, obs, 25)
        runs.append((env.houses[0].to_dict(), seq, subs))
        assert subs.shape[1:] == (k,)
        env.close()
    (h1, s1, r1), (h2, s2, r2) = runs
    assert h1 == h2
    _assert_same_observations(s1, s2)
    assert torch.equal(r1, r2)


def test_a_replayed_episode_in_the_house_already_built_keeps_the_scene():
    """Reset options naming the house that the scene holds skip the rebuild (the K+1 rows of a replayed
    episode share one build), and the episode, camera image included, is the one a fresh env gives;
    another house is built."""
    from pbrl.evaluation.rollout import reset_options

    def episode(env, options):
        obs, info = env.reset(seed=7, options=dict(options))
        return bool(info["reconfigure"]), *_random_walk(env, obs, 15)

    held = gym.make("PBRL-ObjectNav-v0", house_preset="small", obs_mode="rgb+state").unwrapped
    held.reset(seed=3)
    house = held.houses[0]
    goal = held.target_categories[int(held.goal[0])]
    options = reset_options(house.seed, held.pos[0].tolist(), int(held.heading_idx[0]), goal)
    kept, seq, subs = episode(held, options)
    fresh = gym.make("PBRL-ObjectNav-v0", house_preset="small", obs_mode="rgb+state").unwrapped
    built, seq2, subs2 = episode(fresh, options)
    assert not kept and built and held.houses[0] is house
    _assert_same_observations(seq, seq2)
    assert torch.equal(subs, subs2)
    rebuilt, _, _ = episode(held, {"house_seed": int(house.seed) + 1})
    assert rebuilt and held.houses[0].seed == house.seed + 1
    held.close()
    fresh.close()


def test_objective_names():
    e = gym.make("PBRL-ObjectNav-v0", house_preset="small").unwrapped
    assert (
        e.OBJECTIVES
        == OBJECTNAV_OBJECTIVES
        == ("time_efficiency", "path_efficiency", "house_exploration", "object_exploration", "safety")
    )
    e.close()
    f = gym.make("PBRL-FleeNav-v0", house_preset="small").unwrapped
    assert f.OBJECTIVES == FLEENAV_OBJECTIVES
    f.close()
    g = gym.make("PBRL-FleeNav-v0", house_preset="small", weighted_distance=True).unwrapped
    assert g.OBJECTIVES == FLEENAV_OBJECTIVES + ("far_from_initial",)
    g.close()


def test_fleenav_scripted_episode_metrics():
    env = gym.make("PBRL-FleeNav-v0", house_preset="small", house_seeds=[5], max_steps=300).unwrapped
    env.reset(seed=2)
    agent = GreedyGeodesicAgent(env)
    start = env.pos.clone()
    task_return = 0.0
    record = 0.0
    for _ in range(300):
        _, _, term, trunc, info = env.step(agent.act())
        task_return += info["task_reward"][0].item()
        record = max(record, env._from_start()[0].item())
        if term.any() or trunc.any():
            break
    assert term.any()  # the greedy agent stops at a local maximum of the distance from the start
    ell = torch.linalg.norm(env.pos - start).item()
    assert info["success"][0].item() == pytest.approx(min(ell / env.max_euclidean[0].item(), 1.0), abs=1e-5)
    assert 0 < info["success"][0].item() <= 1
    assert 0 <= info["plopl"][0].item() <= 1
    d0 = env._from_start()[0].item()
    # the task return is at least the record distance plus 2x the final distance (the Done bonus)
    assert task_return >= record + 2.0 * d0 - 1e-4


def test_bad_inputs():
    with pytest.raises(ValueError, match="unknown house preset 'mansion'"):
        gym.make("PBRL-ObjectNav-v0", house_preset="mansion")
    with pytest.raises(ValueError, match="unknown house_source 'habitat'"):
        gym.make("PBRL-ObjectNav-v0", house_source="habitat")
    with pytest.raises(ValueError, match=r"unknown object category \['Piano'\]"):
        gym.make("PBRL-ObjectNav-v0", goal_categories=["Piano"])
    with pytest.raises(ValueError, match="unknown obs_mode 'pointcloud'"):
        gym.make("PBRL-ObjectNav-v0", obs_mode="pointcloud")
    with pytest.raises(ValueError, match="unknown task 'sweep'"):
        make_gym_env("sweep")
    env = gym.make("PBRL-ObjectNav-v0", house_preset="robothor", house_split="val").unwrapped
    with pytest.raises(ValueError, match="Bed"):  # not a RoboTHOR category
        env.reset(seed=0, options={"goal_category": "Bed"})
    env.close()


def test_state_observation_layout():
    env = gym.make("PBRL-ObjectNav-v0", house_preset="small", obs_mode="state").unwrapped
    obs, _ = env.reset(seed=1)
    assert set(obs) == {"state", "goal"}
    assert obs["state"].shape == (1, env.state_dim())
    assert env.single_observation_space["state"].shape == (env.state_dim(),)
    # the reachable patch's centre cell is the agent's own (reachable) cell
    w = env.obj_cfg.safety_window
    base = 6 + env.rules.state_task_dim(env.obj_cfg)
    patch = obs["state"][0, base : base + w * w].reshape(w, w)
    assert patch[w // 2, w // 2].item() == 1.0
    env.close()


def test_ai2thor_source_without_assets_says_how_to_get_them(tmp_path, monkeypatch):
    import mani_skill

    from pbrl.envs.houses import ai2thor

    monkeypatch.setattr(mani_skill, "ASSET_DIR", tmp_path)
    with pytest.raises(FileNotFoundError, match="download_asset AI2THOR"):
        ai2thor.check_ai2thor_assets("ProcTHOR")
    with pytest.raises(ValueError, match="unknown AI2-THOR dataset"):
        ai2thor.check_ai2thor_assets("Habitat")


def _envs(*variants: dict):
    """ObjectNav envs on the same small house that differ only in ``variants``."""
    kw = dict(house_preset="small", obs_mode="rgb", resolution=32, house_seeds=[3])
    return [gym.make("PBRL-ObjectNav-v0", **kw, **v).unwrapped for v in variants]


def test_mirrored_episode_flips_the_image_and_swaps_the_turns():
    """Training augmentation (the release, p = 0.5): the image is flipped, RotateLeft/Right swapped."""
    plain, mirrored = _envs({"mirror_probability": 0.0}, {"mirror_probability": 1.0})
    try:
        oa, _ = plain.reset(seed=5)
        ob, _ = mirrored.reset(seed=5)
        assert mirrored.mirrored.all() and not plain.mirrored.any()
        assert torch.equal(plain.pos, mirrored.pos) and torch.equal(plain.heading_idx, mirrored.heading_idx)
        assert torch.equal(ob["rgb"], oa["rgb"].flip(2))
        h0 = int(plain.heading_idx[0])
        plain.step(1)  # RotateRight
        mirrored.step(1)
        steps = int(round(360 / plain.rotate_deg))
        assert int(plain.heading_idx[0]) == (h0 - 1) % steps and int(mirrored.heading_idx[0]) == (h0 + 1) % steps
    finally:
        plain.close()
        mirrored.close()


def test_material_randomisation_changes_colours_not_geometry():
    plain, jittered = _envs({"randomize_materials": 0.0}, {"randomize_materials": 1.0})
    try:
        oa, _ = plain.reset(seed=2)
        ob, _ = jittered.reset(seed=2)
        assert torch.equal(plain.pos, jittered.pos)
        assert not torch.equal(oa["rgb"], ob["rgb"])  # colours differ
        assert torch.equal(plain.visible, jittered.visible)  # same objects in view (segmentation)
    finally:
        plain.close()
        jittered.close()
