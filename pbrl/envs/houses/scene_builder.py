"""Builds a :class:`House` into a ManiSkill scene from SAPIEN primitives (nothing is downloaded).

Each object instance is one static actor (so its segmentation id identifies the instance); floors,
walls and the ceiling are visual-only static actors too. Navigation needs no physics: collisions come
from the house's occupancy raster, so no collision shapes are built. Every actor of house ``i`` lives
only in sub-scene ``i`` (``set_scene_idxs``), so with the GPU backend each env has its own house.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import sapien

from pbrl.envs.houses.house import House, ObjectInstance

_Z_UP = [math.sqrt(0.5), 0.0, -math.sqrt(0.5), 0.0]  # rotates SAPIEN's x-axis cylinders/capsules to z


def _mat(rgb, rough=0.7):
    return sapien.render.RenderMaterial(base_color=[*rgb, 1.0], roughness=rough, metallic=0.0)


def _shade(rgb, k):
    return tuple(float(np.clip(c * k, 0, 1)) for c in rgb)


def object_parts(obj: ObjectInstance) -> list[tuple]:
    """The primitives of one object in its local frame (x: width, y: depth, z up from the base).

    Returns (kind, dims, position, colour) with kind box (dims = half sizes), sphere (radius),
    cylinder_z / capsule_z (radius, half length) or capsule_x (radius, half length).
    """
    sx, sy, sz = obj.size
    if abs(math.sin(obj.yaw)) > 0.5:
        sx, sy = sy, sx
    c, cat = obj.color, obj.category
    hx, hy, hz = sx / 2, sy / 2, sz / 2
    dark, light = _shade(c, 0.55), _shade(c, 1.25)
    parts: list[tuple] = []
    box = lambda h, p, col: parts.append(("box", h, p, col))  # noqa: E731
    if cat == "AlarmClock":
        box((hx, hy, hz * 0.8), (0, 0, hz * 0.8), c)
        box((hx * 0.75, 0.004, hz * 0.55), (0, -hy - 0.004, hz * 0.85), (0.95, 0.95, 0.9))
        parts += [
            ("sphere", hz * 0.35, (-hx * 0.6, 0, sz * 0.85), dark),
            ("sphere", hz * 0.35, (hx * 0.6, 0, sz * 0.85), dark),
        ]
    elif cat == "Apple":
        parts += [
            ("sphere", hx, (0, 0, hx), c),
            ("cylinder_z", (0.006, 0.012), (0, 0, 2 * hx + 0.01), (0.35, 0.2, 0.05)),
        ]
    elif cat == "BaseballBat":
        long_x = sx >= sy
        r = min(hx, hy)
        parts.append(("capsule_x" if long_x else "capsule_y", (r * 0.9, max(hx, hy) - r), (0, 0, r), c))
    elif cat == "BasketBall":
        parts += [("sphere", hx, (0, 0, hx), c), ("box", (hx * 1.01, 0.004, 0.004), (0, 0, hx), (0.1, 0.05, 0.0))]
    elif cat == "Bed":
        box((hx, hy, 0.15), (0, 0, 0.15), _shade(c, 0.5))
        box((hx * 0.97, hy * 0.97, 0.1), (0, 0, 0.4), (0.95, 0.95, 0.95))
        box((hx * 0.98, hy * 0.6, 0.03), (0, -hy * 0.35, 0.52), c)
        box((hx * 0.35, 0.1, 0.06), (-hx * 0.45, hy * 0.8, 0.55), (0.98, 0.98, 0.98))
        box((hx * 0.35, 0.1, 0.06), (hx * 0.45, hy * 0.8, 0.55), (0.98, 0.98, 0.98))
        box((hx, 0.04, hz), (0, hy - 0.04, hz), _shade(c, 0.45))
    elif cat == "Bowl":
        parts += [
            ("cylinder_z", (hx, hz), (0, 0, hz), c),
            ("cylinder_z", (hx * 0.8, hz * 0.3), (0, 0, sz), (0.3, 0.15, 0.05)),
        ]
    elif cat == "Chair":
        box((hx, hy, 0.03), (0, 0, 0.45), c)
        box((hx, 0.03, 0.22), (0, hy - 0.03, 0.7), c)
        for dx in (-1, 1):
            for dy in (-1, 1):
                box((0.02, 0.02, 0.215), (dx * (hx - 0.03), dy * (hy - 0.03), 0.215), dark)
    elif cat == "GarbageCan":
        parts += [("cylinder_z", (hx, hz), (0, 0, hz), c), ("cylinder_z", (hx * 1.05, 0.015), (0, 0, sz), dark)]
    elif cat == "HousePlant":
        parts += [
            ("cylinder_z", (hx * 0.55, sz * 0.18), (0, 0, sz * 0.18), (0.55, 0.3, 0.15)),
            ("sphere", hx * 0.9, (0, 0, sz * 0.6), c),
            ("sphere", hx * 0.6, (0, 0, sz * 0.9), light),
        ]
    elif cat == "Laptop":
        box((hx, hy, 0.012), (0, 0, 0.012), c)
        box((hx, 0.008, hy * 0.85), (0, hy - 0.01, hy * 0.85 + 0.02), c)
        box((hx * 0.9, 0.002, hy * 0.75), (0, hy - 0.02, hy * 0.85 + 0.02), (0.2, 0.45, 0.85))
    elif cat == "Mug":
        parts += [
            ("cylinder_z", (min(hx, hy), hz), (0, 0, hz), c),
            ("box", (0.012, 0.008, hz * 0.5), (min(hx, hy) + 0.01, 0, hz), c),
        ]
    elif cat == "Sofa":
        box((hx, hy, 0.2), (0, 0, 0.22), c)
        box((hx, 0.12, hz * 0.5), (0, hy - 0.12, hz * 0.5 + 0.2), _shade(c, 0.8))
        box((0.1, hy, 0.16), (-hx + 0.1, 0, 0.56), _shade(c, 0.8))
        box((0.1, hy, 0.16), (hx - 0.1, 0, 0.56), _shade(c, 0.8))
        box((hx * 0.45, hy * 0.8, 0.06), (-hx * 0.48, -0.05, 0.47), light)
        box((hx * 0.45, hy * 0.8, 0.06), (hx * 0.48, -0.05, 0.47), light)
    elif cat == "SprayBottle":
        parts += [
            ("cylinder_z", (hx, hz * 0.7), (0, 0, hz * 0.7), c),
            ("cylinder_z", (hx * 0.4, hz * 0.2), (0, 0, sz * 0.8), (0.95, 0.95, 0.95)),
            ("box", (hx * 0.5, hx * 0.9, 0.02), (0, -hx * 0.6, sz * 0.97), (0.95, 0.95, 0.95)),
        ]
    elif cat == "Television":
        box((hx * 0.3, hy, 0.03), (0, 0, 0.03), dark)
        box((0.03, 0.03, 0.06), (0, 0, 0.09), dark)
        box((hx, 0.03, hz * 0.8), (0, 0, hz * 0.8 + 0.12), c)
        box((hx * 0.93, 0.005, hz * 0.72), (0, -0.035, hz * 0.8 + 0.12), (0.1, 0.2, 0.45))
    elif cat == "Toilet":
        parts += [
            ("cylinder_z", (min(hx, hy) * 0.8, 0.2), (0, -hy * 0.2, 0.2), c),
            ("cylinder_z", (min(hx, hy) * 0.95, 0.03), (0, -hy * 0.2, 0.42), _shade(c, 0.9)),
        ]
        box((hx, 0.1, 0.2), (0, hy - 0.1, 0.55), c)
    elif cat == "Vase":
        parts += [
            ("cylinder_z", (hx * 0.8, hz * 0.6), (0, 0, hz * 0.6), c),
            ("sphere", hx, (0, 0, hz * 1.1), c),
            ("cylinder_z", (hx * 0.35, hz * 0.3), (0, 0, sz * 0.85), light),
        ]
    elif cat in ("Counter", "SinkCounter", "Dresser", "TVStand"):
        box((hx, hy, hz - 0.02), (0, 0, hz - 0.02), dark if cat != "TVStand" else c)
        box((hx, hy, 0.02), (0, 0, sz - 0.02), c)
        if cat == "SinkCounter":
            box((hx * 0.35, hy * 0.5, 0.005), (0, 0, sz), (0.6, 0.7, 0.75))
        if cat == "Dresser":
            for k in range(3):
                box((hx * 0.9, 0.005, hz * 0.25), (0, -hy - 0.005, sz * (0.2 + 0.28 * k)), c)
    elif cat == "Fridge":
        box((hx, hy, hz), (0, 0, hz), c)
        box((0.015, 0.02, 0.25), (hx * 0.7, -hy - 0.02, sz * 0.6), (0.3, 0.3, 0.3))
    elif cat in ("DiningTable", "Desk", "CoffeeTable"):
        box((hx, hy, 0.025), (0, 0, sz - 0.025), c)
        for dx in (-1, 1):
            for dy in (-1, 1):
                box((0.025, 0.025, (sz - 0.05) / 2), (dx * (hx - 0.04), dy * (hy - 0.04), (sz - 0.05) / 2), dark)
    elif cat == "Shelf":
        for k in range(3):
            box((hx, hy, 0.015), (0, 0, 0.05 + k * (sz - 0.07) / 2), c)
        box((0.015, hy, hz), (-hx + 0.015, 0, hz), dark)
        box((0.015, hy, hz), (hx - 0.015, 0, hz), dark)
        box((hx, 0.01, hz), (0, hy - 0.01, hz), dark)
    else:
        box((hx, hy, hz), (0, 0, hz), c)
    return parts


def _add_part(builder, kind, dims, pos, color):
    mat = _mat(color)
    if kind == "box":
        builder.add_box_visual(pose=sapien.Pose(pos), half_size=list(dims), material=mat)
    elif kind == "sphere":
        builder.add_sphere_visual(pose=sapien.Pose(pos), radius=float(dims), material=mat)
    elif kind == "cylinder_z":
        builder.add_cylinder_visual(pose=sapien.Pose(pos, _Z_UP), radius=dims[0], half_length=dims[1], material=mat)
    elif kind == "capsule_x":
        builder.add_capsule_visual(pose=sapien.Pose(pos), radius=dims[0], half_length=dims[1], material=mat)
    elif kind == "capsule_y":
        q = [math.sqrt(0.5), 0.0, 0.0, math.sqrt(0.5)]
        builder.add_capsule_visual(pose=sapien.Pose(pos, q), radius=dims[0], half_length=dims[1], material=mat)
    else:
        raise ValueError(f"unknown primitive {kind!r}")


@dataclass
class BuiltHouse:
    """What the scene builder made for one env: instance actors in ``house.objects`` order."""

    house: House
    object_actors: list


class HouseSceneBuilder:
    """Builds houses into a ManiSkill scene (``env.scene``), one house per sub-scene."""

    def __init__(self, env, randomize_materials: float = 0.0):
        self.env = env
        self.randomize_materials = randomize_materials

    def build(self, houses: list[House], rng: np.random.Generator | None = None) -> list[BuiltHouse]:
        scene = self.env.scene
        built = []
        for i, house in enumerate(houses):
            jitter = rng is not None and self.randomize_materials > 0 and rng.random() < self.randomize_materials
            tint = (
                (lambda c: tuple(float(v) for v in np.clip(np.asarray(c) * rng.uniform(0.8, 1.2, 3), 0, 1)))
                if jitter
                else (lambda c: c)
            )
            b = scene.create_actor_builder()
            b.set_scene_idxs([i])
            for r in house.rooms:
                b.add_box_visual(
                    pose=sapien.Pose([(r.x0 + r.x1) / 2, (r.y0 + r.y1) / 2, -0.01]),
                    half_size=[(r.x1 - r.x0) / 2, (r.y1 - r.y0) / 2, 0.01],
                    material=_mat(tint(r.floor_color), 0.5),
                )
            b.add_box_visual(
                pose=sapien.Pose([house.width / 2, house.depth / 2, house.wall_height + 0.01]),
                half_size=[house.width / 2 + 0.1, house.depth / 2 + 0.1, 0.01],
                material=_mat((0.95, 0.95, 0.93)),
            )
            b.initial_pose = sapien.Pose()
            b.build_static(name=f"house{i}_floor")
            b = scene.create_actor_builder()
            b.set_scene_idxs([i])
            for w in house.walls:
                b.add_box_visual(
                    pose=sapien.Pose([(w.x0 + w.x1) / 2, (w.y0 + w.y1) / 2, (w.z0 + w.z1) / 2]),
                    half_size=[(w.x1 - w.x0) / 2, (w.y1 - w.y0) / 2, (w.z1 - w.z0) / 2],
                    material=_mat(tint(w.color)),
                )
            b.initial_pose = sapien.Pose()
            b.build_static(name=f"house{i}_walls")
            actors = []
            for o in house.objects:
                b = scene.create_actor_builder()
                b.set_scene_idxs([i])
                for kind, dims, pos, col in object_parts(o):
                    _add_part(b, kind, dims, pos, tint(col) if o.category not in house.target_categories else col)
                half = o.yaw / 2
                b.initial_pose = sapien.Pose(list(o.position), [math.cos(half), 0.0, 0.0, math.sin(half)])
                actors.append(b.build_static(name=f"house{i}_obj{o.id}_{o.category}"))
            for light in house.lights:
                scene.add_point_light(light["position"], light["color"], scene_idxs=[i])
            built.append(BuiltHouse(house, actors))
        return built
