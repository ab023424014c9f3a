"""AI2-THOR houses: extraction of grid/targets from a tiny scene in ManiSkill's AI2-THOR asset format
(written here: scene JSON, stage and object GLBs, object configs, semantic-id mapping), the house
source over ManiSkill's scene lists, the env built through ManiSkill's own AI2-THOR builder, and the
error paths.

The tiny house, in the house frame (the world is shifted by ORIGIN; faces sit mid-cell at 0.05 m):
two rooms on separate floor meshes, A x in [0.27, 3.27] and B x in [3.27, 6.27], y in [0.27, 3.27];
0.1 m walls along the outside; a partition at x in [3.22, 3.32] with a 1.0 m gap y in [1.27, 2.27]
under a lintel (z >= 2.1) and a Doorway frame in it; a CounterTop with an Apple on it and a
GarbageCan in A, a Bed (yawed 90 degrees) in B, a Painting high on a wall, a Vase outside the walls.
"""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import transforms3d
import trimesh

from pbrl.envs.houses.ai2thor import AI2THORHouseSource, check_ai2thor_assets, dataset_for_preset, scene_list
from pbrl.envs.houses.ai2thor_extraction import AI2THORHouse, AI2THORLayout, extract_house, stage_rotation
from pbrl.envs.houses.categories import PROCTHOR_TARGETS

ORIGIN = (1.75, -4.25, 0.0)  # world position of the house frame's (0, 0, 0)
SCENE = "./2/ProcTHOR-Train-293.scene_instance.json"  # the first train scene of ManiSkill's ProcTHOR list
RES = 0.05
# house-frame boxes (x0, y0, z0, x1, y1, z1) of the stage
FLOORS = [(0.27, 0.27, -0.02, 3.27, 3.27, 0.0), (3.27, 0.27, -0.02, 6.27, 3.27, 0.0)]
WALLS = [
    (0.27, 0.27, 0.0, 6.27, 0.37, 2.5),
    (0.27, 3.17, 0.0, 6.27, 3.27, 2.5),  # south, north
    (0.27, 0.27, 0.0, 0.37, 3.27, 2.5),
    (6.17, 0.27, 0.0, 6.27, 3.27, 2.5),  # west, east
    (3.22, 0.27, 0.0, 3.32, 1.27, 2.5),
    (3.22, 2.27, 0.0, 3.32, 3.27, 2.5),  # partition
    (3.22, 1.27, 2.1, 3.32, 2.27, 2.5),
]  # lintel over the door gap
CEILING = (0.27, 0.27, 2.5, 6.27, 3.27, 2.52)
# objects: (template, type, house-frame centre of the world AABB, local Y-up extents, yaw about up)
OBJECTS = [
    ("objects/CounterTop_1", "CounterTop", (1.0, 2.8, 0.45), (1.0, 0.9, 0.6), 0.0),
    ("objects/Apple_1", "Apple", (1.0, 2.8, 0.95), (0.1, 0.1, 0.1), 0.0),
    ("objects/GarbageCan_1", "GarbageCan", (2.65, 0.65, 0.2), (0.3, 0.4, 0.3), 0.0),
    ("objects/Bed_1", "Bed", (5.0, 2.3, 0.3), (1.4, 0.6, 2.0), 90.0),  # world size (2.0, 1.4, 0.6)
    ("objects/Doorway_1", "Doorway", None, None, 0.0),  # a frame: posts y in [1.22,1.27], [2.27,2.32]
    ("objects/Painting_1", "Painting", (0.45, 1.5, 1.7), (0.6, 0.6, 0.04), 90.0),
    ("objects/Vase_1", "Vase", (6.40, 1.05, 0.15), (0.1, 0.3, 0.1), 0.0),
    ("objects/Fridge_1", "Fridge", (2.6, 2.85, 0.9), (0.6, 1.8, 0.5), 0.0),  # closed box: x 2.3..2.9, y 2.6..3.1
    ("objects/Mug_1", "Mug", (2.6, 2.85, 0.85), (0.1, 0.1, 0.1), 0.0),  # inside the fridge
]
SEMANTIC_IDS = {
    "CounterTop": 11,
    "Apple": 12,
    "GarbageCan": 13,
    "Bed": 14,
    "Doorway": 15,
    "Painting": 16,
    "Vase": 17,
    "Fridge": 18,
    "Mug": 19,
}
_X90 = transforms3d.quaternions.axangle2quat([1, 0, 0], math.radians(90))


def _box(lo, hi):
    lo, hi = np.asarray(lo, float), np.asarray(hi, float)
    return trimesh.creation.box(extents=hi - lo, transform=trimesh.transformations.translation_matrix((lo + hi) / 2))


def _world(box):
    return (
        box[0] + ORIGIN[0],
        box[1] + ORIGIN[1],
        box[2] + ORIGIN[2],
        box[3] + ORIGIN[0],
        box[4] + ORIGIN[1],
        box[5] + ORIGIN[2],
    )


def _homogeneous(rot: np.ndarray) -> np.ndarray:
    out = np.eye(4)
    out[:3, :3] = rot
    return out


def _export(meshes: dict, rot_world_from_local: np.ndarray, path: Path):
    """Write world-frame meshes as a GLB in the local frame that ``rot_world_from_local`` poses."""
    scene = trimesh.Scene()
    for name, mesh in meshes.items():
        m = mesh.copy()
        m.apply_transform(_homogeneous(rot_world_from_local.T))
        scene.add_geometry(m, geom_name=name, node_name=name)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_bytes(scene.export(file_type="glb"))


def write_tiny_assets(asset_dir: Path) -> AI2THORLayout:
    """Write the tiny house as ManiSkill lays out its AI2-THOR assets under ``asset_dir`` (= ASSET_DIR)."""
    layout = AI2THORLayout(asset_dir / "scene_datasets" / "ai2thor")
    stage = {f"floor{i}": _box(*np.reshape(_world(b), (2, 3))) for i, b in enumerate(FLOORS)}
    stage.update({f"wall{i}": _box(*np.reshape(_world(b), (2, 3))) for i, b in enumerate(WALLS)})
    stage["ceiling"] = _box(*np.reshape(_world(CEILING), (2, 3)))
    _export(stage, stage_rotation("ProcTHOR"), layout.stage_glb("stages/ProcTHOR-Train-293"))
    instances = []
    for template, typ, centre, ext, yaw in OBJECTS:
        q = transforms3d.quaternions.axangle2quat([0, 1, 0], math.radians(yaw))
        if typ == "Doorway":  # two posts and a lintel around the gap, given in the world frame about the centre
            centre = (3.27, 1.77, 1.05)
            mesh = trimesh.util.concatenate(
                [
                    _box((-0.05, -0.55, -1.05), (0.05, -0.5, 1.05)),
                    _box((-0.05, 0.5, -1.05), (0.05, 0.55, 1.05)),
                    _box((-0.05, -0.55, 0.95), (0.05, 0.55, 1.05)),
                ]
            )
            rot = transforms3d.quaternions.quat2mat(transforms3d.quaternions.qmult(_X90, q))
            mesh.apply_transform(_homogeneous(rot.T))  # to the object's local Y-up frame
        else:
            mesh = trimesh.creation.box(extents=ext)  # extents in the local Y-up frame
        path = layout.object_glb(template)
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_bytes(trimesh.Scene(mesh).export(file_type="glb"))
        cfg = layout.object_config(template)
        cfg.parent.mkdir(parents=True, exist_ok=True)
        cfg.write_text(json.dumps({"render_asset": f"../assets/{template}.glb", "semantic_id": SEMANTIC_IDS[typ]}))
        cx, cy, cz = centre[0] + ORIGIN[0], centre[1] + ORIGIN[1], centre[2] + ORIGIN[2]
        instances.append(
            {
                "template_name": template,
                "translation": [cx, cz, -cy],
                "rotation": [float(v) for v in q],
                "motion_type": "STATIC",
            }
        )
    scene = {"stage_instance": {"template_name": "stages/ProcTHOR-Train-293"}, "object_instances": instances}
    path = layout.scenes("ProcTHOR") / SCENE
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(scene))
    layout.semantic_mapping().write_text(json.dumps(SEMANTIC_IDS))
    return layout


@pytest.fixture(scope="module")
def tiny(tmp_path_factory):
    root = tmp_path_factory.mktemp("ms_assets")
    layout = write_tiny_assets(root / "data")
    return root, layout, extract_house(layout, "ProcTHOR", SCENE, PROCTHOR_TARGETS, preset="procthor")


def _cell(x, y):
    return int(y / RES), int(x / RES)


def test_house_frame_walls_and_floor(tiny):
    _, _, house = tiny
    assert house.origin == pytest.approx(ORIGIN)
    # extent: floor 0.27..6.27 x 0.27..3.27 plus a 0.25 m margin, in whole cells
    assert (house.width, house.depth) == pytest.approx((131 * RES, 71 * RES))
    g = house.grid
    assert g.shape == (71, 131)
    # the cells under wall faces block (west face x=0.27 -> col 5, partition x=3.22 -> col 64, north y=3.17
    # -> row 63); the door gap below the lintel does not
    assert g.occupancy[_cell(0.28, 1.5)] and g.occupancy[_cell(3.23, 0.8)] and g.occupancy[_cell(4.0, 3.18)]
    assert not g.occupancy[_cell(3.27, 1.77)]  # in the door gap (the lintel is above the agent)
    assert g.occupancy[_cell(0.1, 1.5)] and g.occupancy[_cell(6.45, 1.5)]  # off the floor: blocked
    # reachable: room centres and the middle of the gap; not within the agent radius of a wall
    assert g.reachable[_cell(1.6, 1.6)] and g.reachable[_cell(4.8, 1.0)] and g.reachable[_cell(3.27, 1.77)]
    assert not g.reachable[_cell(0.45, 1.6)]  # 0.08 m from the west wall's inner face
    assert not g.reachable[_cell(3.27, 1.35)]  # gap cell 0.08 m from the partition's end


def test_rooms_and_door(tiny):
    _, _, house = tiny
    by_x = sorted(house.rooms, key=lambda r: r.x0)
    assert len(by_x) == 2
    a, b = by_x
    # interior cells between the inner wall faces: A cols 8..63, B cols 67..122, rows 8..62
    assert (a.x0, a.x1, a.y0, a.y1) == pytest.approx((0.40, 3.20, 0.40, 3.15))
    assert (b.x0, b.x1, b.y0, b.y1) == pytest.approx((3.35, 6.15, 0.40, 3.15))
    assert (a.room_type, b.room_type) == ("kitchen", "bedroom")
    assert len(house.doors) == 1
    d = house.doors[0]
    assert (d.x, d.y, d.width, d.axis) == pytest.approx((3.27, 1.77, 1.1, "y"))
    assert {d.room_a, d.room_b} == {a.id, b.id}


def test_objects_targets_and_parents(tiny):
    _, _, house = tiny
    cats = {o.category: o for o in house.objects}
    # the door and the high painting are left out
    assert set(cats) == {"CounterTop", "Apple", "GarbageCan", "Bed", "Vase", "Fridge", "Mug"}
    assert [o.id for o in house.objects] == [0, 1, 2, 3, 6, 7, 8]  # ids = indices into object_instances
    assert {o.category for o in house.targets()} == {"Apple", "GarbageCan", "Bed", "Vase", "Mug"}
    bed = cats["Bed"]  # yawed 90 degrees: local (1.4 wide, 0.6 high, 2.0 long) -> world (2.0, 1.4, 0.6)
    assert bed.bbox_min == pytest.approx([4.0, 1.6, 0.0], abs=1e-6)
    assert bed.bbox_max == pytest.approx([6.0, 3.0, 0.6], abs=1e-6)
    assert cats["Apple"].parent == cats["CounterTop"].id and cats["Apple"].position[2] == pytest.approx(0.9)
    assert cats["CounterTop"].parent == -1 and cats["Bed"].parent == -1
    assert cats["Mug"].parent == -1  # inside the fridge, not on it
    rooms = {r.room_type: r.id for r in house.rooms}
    assert cats["Bed"].room_id == rooms["bedroom"] and cats["GarbageCan"].room_id == rooms["kitchen"]
    assert cats["Vase"].room_id == -1
    # the counter blocks, the apple on it adds no obstacle of its own
    assert house.grid.occupancy[_cell(0.6, 2.6)]


def test_geodesic_distances_through_the_door(tiny):
    _, _, house = tiny
    g = house.grid
    src = np.zeros(g.shape, bool)
    src[35, 30] = True  # (1.525, 1.775) in room A
    field = g.distance_field(src)
    # straight along row 35 through the gap to col 75 (x = 3.775, 0.25 m before the bed): 45 cells
    assert field[35, 75] == pytest.approx(45 * RES, abs=1e-4)
    assert np.isinf(field[35, 85])  # under the bed
    # from row 12 to row 12 behind the partition: via the gap, whose reachable rows start at 29 (0.18 m
    # radius from the partition end at row 25); lower bound: two straight legs through (3.27, 1.475)
    src[:] = False
    src[12, 30] = True
    d = g.distance_field(src)[12, 100]
    lower = 2 * math.hypot(3.27 - 1.525, 1.475 - 0.625)
    # upper: the same legs on the 8-connected grid (octile length, 8.1% over Euclidean at this slope)
    assert lower <= d <= lower * 1.10


def test_json_round_trip_keeps_the_ai2thor_fields(tiny):
    _, _, house = tiny
    back = AI2THORHouse.from_json(house.to_json())
    assert back.scene_file == SCENE and back.dataset == "ProcTHOR" and tuple(back.origin) == pytest.approx(ORIGIN)
    assert (back.grid.reachable == house.grid.reachable).all()


def test_source_splits_and_unreachable_targets(tiny):
    root, layout, _ = tiny
    src = AI2THORHouseSource("ProcTHOR", PROCTHOR_TARGETS, "procthor", root=layout.root)
    assert len(src.split_seeds("train")) == 10_000 and len(src.split_seeds("val")) == 1000
    assert src.splits["train"][0] == SCENE == scene_list("ProcTHOR")[0]
    house = src.house("train", 0)
    # the Vase behind the east wall and the Mug in the fridge are visible from no reachable cell within
    # 1 m: not target instances
    assert {o.category for o in house.targets()} == {"Apple", "GarbageCan", "Bed"}
    assert src.house("train", 0) is house  # cached
    with pytest.raises(FileNotFoundError, match="scene not found"):
        src.house("train", 1)  # a scene of the list that is not on disk
    with pytest.raises(ValueError, match="seed 10000 is out of range"):
        src.house("train", 10_000)
    layout.scenes("RoboTHOR").mkdir(parents=True, exist_ok=True)
    robothor = AI2THORHouseSource("RoboTHOR", PROCTHOR_TARGETS, "robothor", root=layout.root)
    assert (len(robothor.split_seeds("train")), len(robothor.split_seeds("val"))) == (60, 15)
    with pytest.raises(ValueError, match="no 'test' scenes"):
        robothor.split_seeds("test")


def test_bad_scene_files_name_the_problem(tmp_path, tiny):
    _, layout, _ = tiny
    bad = tmp_path / "scene_datasets" / "ai2thor"
    scenes = AI2THORLayout(bad).scenes("ProcTHOR")
    scenes.mkdir(parents=True)
    (scenes / "x.scene_instance.json").write_text(json.dumps({"object_instances": []}))
    with pytest.raises(ValueError, match="lacks 'stage_instance'"):
        extract_house(AI2THORLayout(bad), "ProcTHOR", "x.scene_instance.json", PROCTHOR_TARGETS)
    (scenes / "y.scene_instance.json").write_text("{not json")
    with pytest.raises(ValueError, match="does not parse"):
        extract_house(AI2THORLayout(bad), "ProcTHOR", "y.scene_instance.json", PROCTHOR_TARGETS)
    with pytest.raises(ValueError, match="has no AI2-THOR dataset"):
        dataset_for_preset("small", None)
    assert dataset_for_preset("robothor", None) == "RoboTHOR"


def test_without_assets_the_env_says_how_to_get_them(tmp_path, monkeypatch):
    import gymnasium as gym
    import mani_skill

    import pbrl.envs  # noqa: F401

    monkeypatch.setattr(mani_skill, "ASSET_DIR", tmp_path)
    with pytest.raises(FileNotFoundError, match=r"download_asset AI2THOR"):
        check_ai2thor_assets("RoboTHOR")
    with pytest.raises(FileNotFoundError, match=r"python -m mani_skill.utils.download_asset AI2THOR"):
        gym.make("PBRL-ObjectNav-v0", house_source="ai2thor", house_preset="robothor")


ENV_SCRIPT = r"""
import json, sys, torch
torch.set_num_threads(1)
import gymnasium as gym
import pbrl.envs  # noqa: F401
from pbrl.envs.houses.ai2thor_extraction import AI2THORHouse
env = gym.make("PBRL-ObjectNav-v0", house_source="ai2thor", house_preset="procthor", house_seeds=[0],
               resolution=64, obs_mode="rgb").unwrapped
obs, info = env.reset(seed=0, options=dict(goal_category="Bed", start_position=[5.0, 1.0], start_heading=3))
house = env.houses[0]
slots = {o.category: k for k, o in enumerate(house.objects)}
lut = env.ht.seg_to_slot[0]
ids = [int(a.per_scene_id[0]) for a in env.object_actors[0]]
seg = env._render()["segmentation"]
out = dict(
    is_ai2thor=isinstance(house, AI2THORHouse),
    names=[a.name for a in env.object_actors[0]],
    lut_ok=all(int(lut[i]) == k for k, i in enumerate(ids)),
    bed_pixels=int((seg == ids[slots["Bed"]]).sum()),
    visible={c: bool(env.visible[0, k]) for c, k in slots.items()},
    mount=env.agent_mount.pose.p[0].tolist(),
    rgb_std=float(obs["rgb"].float().std()),
)
obs, reward, term, trunc, info = env.step(3)  # Done, in front of the bed
out.update(success=bool(info["success"][0]), task_reward=float(info["task_reward"][0]), terminated=bool(term[0]))
print("RESULT" + json.dumps(out))
"""


def test_env_builds_through_maniskills_ai2thor_builder(tiny):
    """The whole path on the tiny scene: ManiSkill's ProcTHORSceneBuilder builds it from the GLBs,
    our actors/segmentation table match the extracted instances, the bed in front is seen, Done succeeds.
    A subprocess, because ManiSkill fixes its asset paths (MS_ASSET_DIR) at import."""
    root, _, house = tiny
    env = dict(os.environ, MS_ASSET_DIR=str(root), OMP_NUM_THREADS="1")
    proc = subprocess.run([sys.executable, "-c", ENV_SCRIPT], env=env, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr[-3000:]
    line = [ln for ln in proc.stdout.splitlines() if ln.startswith("RESULT")][-1]
    out = json.loads(line[len("RESULT") :])
    assert out["is_ai2thor"]
    assert [n.split("/")[-1] for n in out["names"]] == [
        "CounterTop_1_0",
        "Apple_1_1",
        "GarbageCan_1_2",
        "Bed_1_3",
        "Fridge_1_7",
    ]
    assert out["lut_ok"]
    assert out["bed_pixels"] > 0
    assert out["visible"]["Bed"] and not out["visible"]["GarbageCan"]
    # the camera sits at the house-frame pose shifted by the origin, at camera height above the floor
    assert out["mount"] == pytest.approx([5.0 + ORIGIN[0], 1.0 + ORIGIN[1], 0.87], abs=1e-4)
    assert out["rgb_std"] > 1.0
    assert out["success"] and out["task_reward"] == pytest.approx(10.0) and out["terminated"]
