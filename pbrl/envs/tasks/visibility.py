"""Geometric (render-free) object visibility on the stacked house tensors.

The SAPIEN env calls an instance *visible* when it covers at least ``visible_pixel_fraction`` of the
agent camera image (segmentation pixels), lies within ``visibility_distance`` (2-D distance from the
agent to its footprint) and is a valid slot. :func:`geometric_visibility` computes the same rule
without rendering, for every (env, object) pair at once:

1. **Distance and validity** (cheap, all N x O pairs): ``box_distance <= visibility_distance`` and
   ``obj_valid`` (and ``candidates``). Only the surviving pairs are gathered for the rest.
2. **Projected area in the frustum.** Each object is its axis-aligned box. Its faces that face the
   camera (the top when the camera is above it, one side per horizontal axis when the camera is
   outside the box's extent on that axis; never the bottom, which rests on the floor or on a
   receptacle) are cut into ``k x k`` patches. A patch contributes its image-plane area
   (``area * |n . (P - C)| / depth^3``, focal length 1) times the fraction of its projected bounding
   rectangle that lies inside the image square ``[-tan(fov/2), tan(fov/2)]^2``, so a thin sliver at
   the image border counts with roughly its true area, as pixels do.
3. **Occlusion on the height map.** Each patch with a share of the image is tested at its centre: the
   camera -> patch-centre ray is marched over the grid (half-cell steps, like
   ``NavigationGrid.line_of_sight``) and is blocked where a cell's height (wall or furniture top)
   rises above the ray. The object's own cells never block; neither do its receptacle's cells when
   ``ignore_receptacle`` (off by default: the ray descends onto an object on a receptacle, so the
   receptacle top cannot rise above it, and it rightly blocks when the camera is below the top, as
   for a 0.9 m counter or a 1 m shelf seen from 0.87 m).
4. Visible when the unoccluded in-view area is at least ``visible_fraction`` of the image area.

The camera is at ``camera_height`` above ``pos``, yaw = ``heading``, pitched down by ``horizon``
degrees (the SAPIEN env's mount quaternion ``Rz(yaw) * Ry(pitch)``; camera x forward, y left, z up).
"""

from __future__ import annotations

import math

import numpy as np
import torch

from pbrl.envs.houses.categories import CATEGORIES
from pbrl.envs.houses.house import House
from pbrl.envs.tasks.house_tensors import HouseTensors

NEAR = 0.02  # the SAPIEN camera's near plane (m)


def _part_top(kind: str, dims, pos) -> float:
    if kind == "box":
        return pos[2] + dims[2]
    if kind == "sphere":
        return pos[2] + dims
    if kind == "cylinder_z":
        return pos[2] + dims[1]
    return pos[2] + dims[0]  # capsules lying along x or y: their radius


def object_visual_tops(house: House) -> np.ndarray:
    """float32 [len(house.objects)]: the height of the top of what the scene builder draws for each
    object (``scene_builder.object_parts``), which can be well below its box top: a sofa's box reaches
    0.9 m, its back and arms 0.7 m. Objects of categories the procedural builder does not know (AI2-THOR
    meshes) keep their box top."""
    from pbrl.envs.houses.scene_builder import object_parts

    tops = np.empty(len(house.objects), np.float32)
    for j, ob in enumerate(house.objects):
        if ob.category in CATEGORIES:
            tops[j] = ob.position[2] + max(_part_top(kind, dims, pos) for kind, dims, pos, _ in object_parts(ob))
        else:
            tops[j] = ob.bbox_max[2]
    return tops


def camera_frame(heading: torch.Tensor, horizon_deg: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """Forward, left and up unit vectors [..., 3] of the camera for yaw ``heading`` (rad) and pitch
    ``horizon_deg`` (degrees, positive = looking down)."""
    p = torch.deg2rad(horizon_deg)
    cy, sy, cp, sp = torch.cos(heading), torch.sin(heading), torch.cos(p), torch.sin(p)
    zero = torch.zeros_like(cy)
    fwd = torch.stack([cy * cp, sy * cp, -sp], -1)
    left = torch.stack([-sy, cy, zero], -1)
    up = torch.stack([cy * sp, sy * sp, cp], -1)
    return fwd, left, up


def _face_patches(lo: torch.Tensor, hi: torch.Tensor, cam: torch.Tensor, k: int):
    """Patch corners of the camera-facing box faces of M boxes.

    Returns corners [M, 3, k, k, 4, 3] (face a is perpendicular to axis a; the z face is the top
    only; corners in counter-clockwise order in the face's (b, c) axes), the normal distance
    |n . (C - face)| [M, 3] and a face mask [M, 3].
    """
    m = lo.shape[0]
    dev, dt = lo.device, lo.dtype
    g = torch.arange(k + 1, device=dev, dtype=dt) / k
    ext = hi - lo
    out, dists, masks = [], [], []
    for a in range(3):
        b, c = (a + 1) % 3, (a + 2) % 3
        if a == 2:
            face = hi[:, 2]
            mask = cam[:, 2] > hi[:, 2]
        else:
            below, above = cam[:, a] < lo[:, a], cam[:, a] > hi[:, a]
            face = torch.where(below, lo[:, a], hi[:, a])
            mask = below | above
        grid = torch.empty(m, k + 1, k + 1, 3, device=dev, dtype=dt)
        grid[..., a] = face[:, None, None]
        grid[..., b] = lo[:, b, None, None] + g[None, :, None] * ext[:, b, None, None]
        grid[..., c] = lo[:, c, None, None] + g[None, None, :] * ext[:, c, None, None]
        corners = torch.stack([grid[:, :-1, :-1], grid[:, 1:, :-1], grid[:, 1:, 1:], grid[:, :-1, 1:]], -2)
        out.append(corners)
        dists.append((cam[:, a] - face).abs())
        masks.append(mask)
    return torch.stack(out, 1), torch.stack(dists, 1), torch.stack(masks, 1)


def _in_box_2d(xy: torch.Tensor, lo: torch.Tensor, hi: torch.Tensor) -> torch.Tensor:
    return (xy[..., 0] >= lo[..., 0]) & (xy[..., 0] <= hi[..., 0]) & (xy[..., 1] >= lo[..., 1]) & (xy[..., 1] <= hi[..., 1])


def _occluded(ht: HouseTensors, env: torch.Tensor, cam: torch.Tensor, pts: torch.Tensor,
              ign_lo: torch.Tensor, ign_hi: torch.Tensor) -> torch.Tensor:
    """bool [R]: the ray cam [R, 3] -> pts [R, 3] of env ``env`` [R] passes below an obstacle top.

    Cells whose square overlaps one of the 2-D boxes ``ign_lo/ign_hi`` [R, B, 2] never block.
    """
    r = pts.shape[0]
    if r == 0:
        return torch.zeros(0, dtype=torch.bool, device=pts.device)
    res = ht.resolution
    step = res * 0.5
    delta = pts - cam
    length = torch.linalg.norm(delta[:, :2], dim=-1)  # [R]
    s_max = max(int(math.ceil(float(length.max()) / step)), 1)
    s = torch.arange(1, s_max + 1, device=pts.device, dtype=pts.dtype) * step  # [S]
    t = s[None] / length.clamp(min=1e-6)[:, None]  # [R, S]
    along = t < 1.0
    xy = cam[:, None, :2] + t[..., None] * delta[:, None, :2]
    z = cam[:, None, 2] + t * delta[:, None, 2]
    row = torch.floor(xy[..., 1] / res).long()
    col = torch.floor(xy[..., 0] / res).long()
    h, w = ht.heights.shape[1:]
    inside = (row >= 0) & (col >= 0) & (row < h) & (col < w)
    e = env[:, None].expand_as(row)
    hgt = ht.heights[e, row.clamp(0, h - 1), col.clamp(0, w - 1)]
    blocked = along & inside & (hgt > z)
    # cells overlapping an ignored footprint: the cell square [c*res, (c+1)*res) meets the box
    cell_lo = torch.stack([col * res, row * res], -1).to(pts.dtype)  # [R, S, 2]
    cell_hi = cell_lo + res
    ign = ((cell_hi[:, :, None] > ign_lo[:, None]) & (cell_lo[:, :, None] < ign_hi[:, None])).all(-1).any(-1)
    return (blocked & ~ign).any(-1)


def geometric_visibility(ht: HouseTensors, pos: torch.Tensor, heading: torch.Tensor, horizon: torch.Tensor, *,
                         camera_height: float, fov_degrees: float, visibility_distance: float,
                         candidates: torch.Tensor | None = None, visible_fraction: float = 0.001,
                         **kwargs) -> torch.Tensor:
    """bool [N, O]: objects that cover at least ``visible_fraction`` of the camera image, unoccluded,
    within ``visibility_distance`` (2-D, agent -> footprint) and valid (see the module docstring).

    ``pos`` [N, 2] agent positions (house frame), ``heading`` [N] yaw (rad), ``horizon`` [N] camera
    pitch (degrees, positive down); ``candidates`` bool [N, O] restricts the pairs tested; other
    keyword arguments go to :func:`visible_image_fraction`.
    """
    frac = visible_image_fraction(ht, pos, heading, horizon, camera_height=camera_height, fov_degrees=fov_degrees,
                                  visibility_distance=visibility_distance, candidates=candidates, **kwargs)
    return (frac >= visible_fraction) & (frac > 0)


def visible_image_fraction(ht: HouseTensors, pos: torch.Tensor, heading: torch.Tensor, horizon: torch.Tensor, *,
                           camera_height: float, fov_degrees: float, visibility_distance: float,
                           candidates: torch.Tensor | None = None, visual_top: torch.Tensor | None = None,
                           patches: int = 8, occlusion_patches: int = 4, ignore_receptacle: bool = False) -> torch.Tensor:
    """float [N, O]: the fraction of the camera image that each object's unoccluded box covers; 0 for
    pairs beyond ``visibility_distance``, invalid slots and non-``candidates``.

    ``visual_top`` [N, O] (default: ``ht.obj_visual_top`` when the house tensors carry it, else the box
    tops) replaces the box top by the top of the drawn shape (:func:`object_visual_tops`).

    ``patches`` x ``patches`` area patches per box face; occlusion is tested once per block of them
    (``occlusion_patches`` x ``occlusion_patches`` blocks per face), at the block's in-view centroid.
    """
    if patches % occlusion_patches:
        raise ValueError(f"patches ({patches}) must be a multiple of occlusion_patches ({occlusion_patches})")
    n, o = ht.obj_valid.shape
    dev = pos.device
    pos = pos.to(ht.obj_lo.dtype)
    mask = ht.obj_valid & (ht.box_distance(pos) <= visibility_distance)
    if candidates is not None:
        mask = mask & candidates
    out = torch.zeros(n, o, dtype=ht.obj_lo.dtype, device=dev)
    pairs = mask.nonzero()
    if pairs.shape[0] == 0:
        return out
    env, obj = pairs[:, 0], pairs[:, 1]
    m = env.shape[0]
    lo, hi = ht.obj_lo[env, obj], ht.obj_hi[env, obj]  # [M, 3]
    if visual_top is None:
        visual_top = getattr(ht, "obj_visual_top", None)
    if visual_top is not None:
        hi = torch.cat([hi[:, :2], torch.maximum(visual_top.to(hi.dtype)[env, obj], lo[:, 2])[:, None]], -1)
    cam = torch.cat([pos[env], torch.full_like(pos[env, :1], camera_height)], -1)  # [M, 3]
    fwd, left, up = camera_frame(heading.to(lo.dtype)[env], horizon.to(lo.dtype)[env])  # [M, 3]
    tan = math.tan(math.radians(fov_degrees) / 2)
    kf, kc = int(patches), int(occlusion_patches)

    # --- image area of each camera-facing patch inside the image square
    corners, _, fmask = _face_patches(lo, hi, cam, kf)  # [M, 3, kf, kf, 4, 3]
    d = corners - cam[:, None, None, None, None]
    view = lambda v: v[:, None, None, None, None]  # noqa: E731
    xc = (d * view(fwd)).sum(-1)  # depth [M, 3, kf, kf, 4]
    front = (xc > NEAR).all(-1) & fmask[:, :, None, None]
    xs = xc.clamp(min=NEAR)
    iu, iv = (d * view(left)).sum(-1) / xs, (d * view(up)).sum(-1) / xs
    quad = 0.5 * (iu * iv.roll(-1, -1) - iu.roll(-1, -1) * iv).sum(-1).abs()  # projected area (shoelace)
    u0, u1 = iu.amin(-1), iu.amax(-1)
    v0, v1 = iv.amin(-1), iv.amax(-1)
    clipped = (u1.clamp(max=tan) - u0.clamp(min=-tan)).clamp(min=0) * (v1.clamp(max=tan) - v0.clamp(min=-tan)).clamp(min=0)
    frac = clipped / ((u1 - u0) * (v1 - v0)).clamp(min=1e-12)
    area = torch.where(front, quad * frac.clamp(max=1.0), torch.zeros_like(quad))  # [M, 3, kf, kf]

    # --- occlusion, once per block of patches with a share of the image, at its in-view centroid
    r = kf // kc
    centre = corners.mean(-2)  # [M, 3, kf, kf, 3]
    blk_area = area.reshape(m, 3, kc, r, kc, r)
    blk_w = blk_area.sum((3, 5))  # [M, 3, kc, kc]
    blk_c = (centre.reshape(m, 3, kc, r, kc, r, 3) * blk_area[..., None]).sum((3, 5)) / blk_w.clamp(min=1e-12)[..., None]
    blk_w = blk_w.reshape(m, -1)
    blk_c = blk_c.reshape(m, -1, 3)
    live = (blk_w > 0).nonzero()
    if live.shape[0]:
        m_idx, p_idx = live[:, 0], live[:, 1]
        ign_lo, ign_hi = [lo[m_idx, None, :2]], [hi[m_idx, None, :2]]
        if ignore_receptacle:
            pe, par = env[m_idx], ht.obj_parent[env, obj][m_idx]
            has, pp = par >= 0, par.clamp(min=0)
            plo, phi = ht.obj_lo[pe, pp, :2], ht.obj_hi[pe, pp, :2]
            plo = torch.where(has[:, None], plo, torch.full_like(plo, float("inf")))  # no receptacle: an empty box
            phi = torch.where(has[:, None], phi, torch.full_like(phi, float("-inf")))
            ign_lo.append(plo[:, None]); ign_hi.append(phi[:, None])
        occ = _occluded(ht, env[m_idx], cam[m_idx], blk_c[m_idx, p_idx], torch.cat(ign_lo, 1), torch.cat(ign_hi, 1))
        blk_w = blk_w.clone()
        blk_w[m_idx[occ], p_idx[occ]] = 0.0
    out[env, obj] = blk_w.sum(-1) / (2 * tan) ** 2
    return out
