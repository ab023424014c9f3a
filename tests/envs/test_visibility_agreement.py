"""Geometric visibility (pbrl/envs/tasks/visibility.py) against the SAPIEN env's segmentation
visibility (issue 12, item 2): the same rule, one from rendered pixels, one from the house tensors.

Over >= 20 procedural houses and >= 2,000 poses (a uniformly drawn reachable position, a random
heading index and a horizon in {-30, 0, 30, 60}) the two must agree on >= 95 % of the (pose,
instance) pairs; the test prints that figure, the agreement over the pairs that either method calls
visible and their count. A hand-built case checks that a wall hides an object that is visible
without it, for both methods.
"""

from __future__ import annotations

import dataclasses
import time

import gymnasium as gym
import numpy as np
import torch

from pbrl.envs.houses.house import Wall
from pbrl.envs.tasks.visibility import geometric_visibility, object_visual_parts

HOUSES = 20
POSES_PER_HOUSE = 100
HORIZONS = (-30.0, 0.0, 30.0, 60.0)


def sapien_view(env, pose=None, **reset) -> dict:
    """Everything this test reads or sets inside the SAPIEN env; adapt it here when the env changes.

    ``reset`` kwargs: ``env.reset(**reset)`` first. Always returns the current ``house``, its house
    tensors ``ht`` and the camera ``params`` that geometric visibility takes. With ``pose`` =
    (xy, heading_idx, horizon_deg): puts the agent there, renders the agent camera and adds the pose
    as tensors (``pos`` [1, 2], ``heading`` [1] rad, ``horizon`` [1] deg) and the segmentation
    visibility ``visible`` bool [1, O].
    """
    if reset:
        env.reset(**reset)
    out = {
        "house": env.houses[0],
        "ht": env.ht,
        "params": dict(
            camera_height=env.camera_height,
            fov_degrees=env.fov_degrees,
            visibility_distance=env.visibility_distance,
            visible_fraction=env.visible_pixel_fraction,
        ),
    }
    if pose is not None:
        xy, heading_idx, horizon = pose
        env.pos[:] = torch.as_tensor(np.asarray(xy, np.float32), device=env.pos.device)
        env.heading_idx[:] = int(heading_idx)
        env.horizon[:] = float(horizon)
        env._update_mount()
        out["visible"] = env._compute_visibility(env._render()["segmentation"]).cpu()
        out.update(pos=env.pos.clone().cpu(), heading=env.heading().clone().cpu(), horizon=env.horizon.clone().cpu())
    return out


def geometric(house, ht, pos, heading, horizon, params) -> torch.Tensor:
    """Geometric visibility bool [P, O] of P poses in env 0's house (the house tensors repeated P
    times: one batched call), with the drawn parts of the house's objects as their shapes."""
    p = pos.shape[0]
    dev = ht.obj_lo.device
    batch = dataclasses.replace(
        ht,
        **{
            f.name: getattr(ht, f.name)[:1].expand(p, *getattr(ht, f.name).shape[1:])
            for f in dataclasses.fields(ht)
            if isinstance(getattr(ht, f.name), torch.Tensor)
        },
    )
    lo, hi, valid = object_visual_parts(house)
    o = ht.obj_valid.shape[1]
    parts = [
        torch.zeros(o, *lo.shape[1:]),
        torch.zeros(o, *hi.shape[1:]),
        torch.zeros(o, valid.shape[1], dtype=torch.bool),
    ]
    for t, v in zip(parts, (lo, hi, valid)):
        t[: len(v)] = torch.as_tensor(v)
    parts = tuple(t.to(dev)[None].expand(p, *t.shape) for t in parts)
    return geometric_visibility(batch, pos.to(dev), heading.to(dev), horizon.to(dev), parts=parts, **params).cpu()


def random_reachable_xy(house, rng) -> np.ndarray:
    """A uniformly drawn position on the house's reachable cells (not only cell centres)."""
    cells = np.argwhere(house.grid.reachable)
    while True:
        r, c = cells[rng.integers(len(cells))]
        xy = (np.array([c, r]) + rng.random(2)) * house.grid.resolution
        if house.grid.is_reachable(xy):
            return xy


def test_geometric_and_segmentation_visibility_agree():
    import pbrl.envs  # noqa: F401

    t0 = time.perf_counter()
    env = gym.make(
        "PBRL-ObjectNav-v0", obs_mode="rgb+state", house_preset="procthor", house_split="val", resolution=64
    ).unwrapped
    rng = np.random.default_rng(12)
    seeds = list(env.preset.seeds("val"))[:HOUSES]
    pairs = agree = either = agree_either = 0
    seg_only: dict[str, int] = {}
    geo_only: dict[str, int] = {}
    poses = 0
    for s in seeds:
        view = sapien_view(env, seed=0, options={"house_seed": int(s)})
        house, ht, valid = view["house"], view["ht"], view["ht"].obj_valid[0].cpu()
        views = [
            sapien_view(env, (random_reachable_xy(house, rng), int(rng.integers(12)), float(rng.choice(HORIZONS))))
            for _ in range(POSES_PER_HOUSE)
        ]
        seg = torch.cat([v["visible"] for v in views])
        geo = geometric(
            house, ht, *(torch.cat([v[k] for v in views]) for k in ("pos", "heading", "horizon")), view["params"]
        )
        poses += len(views)
        pairs += int(valid.sum()) * len(views)
        agree += int(((seg == geo) & valid).sum())
        e = (seg | geo) & valid
        either += int(e.sum())
        agree_either += int((e & (seg == geo)).sum())
        for i, j in torch.nonzero(e & (seg != geo)).tolist():
            d = seg_only if seg[i, j] else geo_only
            d[house.objects[j].category] = d.get(house.objects[j].category, 0) + 1
    env.close()
    overall, on_either = agree / pairs, agree_either / max(either, 1)
    print(
        f"\nvisibility agreement over {len(seeds)} houses, {poses} poses: {overall:.4f} of {pairs} (pose, instance) "
        f"pairs; {on_either:.4f} of the {either} pairs either method calls visible "
        f"(segmentation only: {sum(seg_only.values())} {dict(sorted(seg_only.items()))}; "
        f"geometric only: {sum(geo_only.values())} {dict(sorted(geo_only.items()))}); {time.perf_counter() - t0:.1f} s"
    )
    assert len(seeds) >= 20 and poses >= 2000
    assert overall >= 0.95
    assert either >= 200  # enough informative pairs for the next bound to mean something
    assert on_either >= 0.90


def _tiny(wall: bool):
    from tests.envs.tiny_house import make_tiny_house

    house = make_tiny_house()
    if wall:  # a full-height wall segment between the agent and the ball; the room stays connected around it
        house.walls.append(Wall(0, 3.0, 1.2, 3.05, 1.8, 0.0, 2.5, (0.9, 0.9, 0.9)))
    return house


def test_wall_hides_an_object_from_both_methods():
    import pbrl.envs  # noqa: F401

    open_house, walled = _tiny(False), _tiny(True)
    env = gym.make(
        "PBRL-ObjectNav-v0", obs_mode="rgb+state", house_preset="procthor", houses=[open_house, walled], resolution=64
    ).unwrapped
    opts = {"goal_category": "BasketBall", "start_position": (1.025, 1.525), "start_heading": 0}
    pose = ((2.6, 1.5), 0, 30.0)  # 0.88 m west of the ball, facing it, looking down 30 degrees
    got = {}
    for name, reset in (("open", dict(seed=0, options=opts)), ("walled", dict(options={**opts, "reconfigure": True}))):
        view = sapien_view(env, **reset)
        assert len(view["house"].walls) == (5 if name == "walled" else 4)
        v = sapien_view(env, pose)
        ball = [j for j, o in enumerate(view["house"].objects) if o.category == "BasketBall"][0]
        geo = geometric(view["house"], view["ht"], v["pos"], v["heading"], v["horizon"], view["params"])
        got[name] = (bool(v["visible"][0, ball]), bool(geo[0, ball]))
    env.close()
    assert got["open"] == (True, True), got
    assert got["walled"] == (False, False), got


def test_the_top_of_an_object_over_a_shelf_edge_needs_more_than_one_occlusion_ray_per_face():
    """A pose where the demo policy's grid and SAPIEN episodes part (session 27): from 0.87 m an apple
    on a 1.05 m shelf shows its top over the edge. The default model's one occlusion ray per face (to
    the face's centroid, below the edge) hides it; 2 x 2 rays per face see it, as segmentation does."""
    import pbrl.envs  # noqa: F401

    env = gym.make("PBRL-ObjectNav-v0", obs_mode="rgb+state", house_preset="small", resolution=64).unwrapped
    view = sapien_view(env, seed=0, options={"house_seed": 1000082, "goal_category": "Apple"})
    v = sapien_view(env, ((3.217, 0.709), 6, 0.0))
    house = view["house"]
    apple = [i for i, o in enumerate(house.objects) if o.category == "Apple"][0]
    assert house.objects[house.objects[apple].parent].category == "Shelf"
    pose = (v["pos"], v["heading"], v["horizon"])
    one_ray = geometric(house, view["ht"], *pose, view["params"])[0, apple]
    four_rays = geometric(house, view["ht"], *pose, {**view["params"], "occlusion_patches": 2})[0, apple]
    env.close()
    assert (bool(v["visible"][0, apple]), bool(one_ray), bool(four_rays)) == (True, False, True)


def test_batched_call_equals_one_call_per_env_and_candidates_restrict():
    """No SAPIEN: envs in different houses in one call give what each gives alone; ``candidates``
    only removes pairs."""
    from pbrl.envs.houses.generator import generate_house
    from pbrl.envs.houses.presets import get_preset
    from pbrl.envs.tasks.house_tensors import HouseTensors

    preset = get_preset("small")
    houses = [generate_house(s, preset) for s in (1_000_000, 1_000_001, 1_000_002)]
    rng = np.random.default_rng(3)
    params = dict(camera_height=0.87, fov_degrees=63.453, visibility_distance=1.0)

    def parts_of(hs, o):
        out = [
            torch.zeros(len(hs), o, 6, 3),
            torch.zeros(len(hs), o, 6, 3),
            torch.zeros(len(hs), o, 6, dtype=torch.bool),
        ]
        for i, h in enumerate(hs):
            for t, v in zip(out, object_visual_parts(h, max_parts=6)):
                t[i, : len(v)] = torch.as_tensor(v)
        return tuple(out)

    seen = 0
    for _ in range(30):
        # a pose next to an object so that something is usually in view
        pos, heading, horizon = [], [], []
        for h in houses:
            ob = h.objects[rng.integers(len(h.objects))]
            near = np.argwhere(h.grid.cells_near_box(ob.bbox_min, ob.bbox_max, 0.6))
            cell = near[rng.integers(len(near))] if len(near) else np.argwhere(h.grid.reachable)[0]
            pos.append(h.grid.cell_to_world(cell))
            heading.append(rng.integers(12) * np.pi / 6)
            horizon.append(rng.choice(HORIZONS))
        pos, heading, horizon = (torch.tensor(np.array(x), dtype=torch.float32) for x in (pos, heading, horizon))
        ht = HouseTensors.build(houses, None, list(preset.target_categories), "cpu")
        o = ht.obj_valid.shape[1]
        both = geometric_visibility(ht, pos, heading, horizon, parts=parts_of(houses, o), **params)
        for i, h in enumerate(houses):
            one = HouseTensors.build([h], None, list(preset.target_categories), "cpu")
            alone = geometric_visibility(
                one,
                pos[i : i + 1],
                heading[i : i + 1],
                horizon[i : i + 1],
                parts=parts_of([h], one.obj_valid.shape[1]),
                **params,
            )
            k = len(h.objects)
            assert torch.equal(both[i, :k], alone[0, :k])
            assert not both[i, k:].any()
        cand = torch.rand(both.shape, generator=torch.Generator().manual_seed(seen)) < 0.5
        restricted = geometric_visibility(
            ht, pos, heading, horizon, parts=parts_of(houses, o), candidates=cand, **params
        )
        assert torch.equal(restricted, both & cand)
        seen += int(both.sum())
    assert seen > 0
