"""Geometric (render-free) object visibility on the stacked house tensors.

The SAPIEN env calls an instance *visible* when it covers at least ``visible_pixel_fraction`` of the
agent camera image (segmentation pixels), lies within ``visibility_distance`` (2-D distance from the
agent to its footprint) and is a valid slot. :func:`geometric_visibility` computes the same rule
without rendering, for every (env, object) pair at once:

1. **Distance and validity** (cheap, all N x O pairs): ``box_distance <= visibility_distance`` and
   ``obj_valid`` (and ``candidates``). Only the surviving pairs are gathered (``nonzero``) for the rest.
2. **Shape.** An object is the set of boxes of the primitives it is drawn with (``parts``, from
   :func:`object_visual_parts`: a chair is its seat, back and legs, not its bounding box); without
   parts, its box with the top lowered to ``visual_top`` (:func:`object_visual_tops`); else its box.
   Boxes wholly outside one side of the frustum are dropped.
3. **Projected area in the frustum.** The faces of each box that face the camera (the top when the
   camera is above it, one side per horizontal axis when the camera is outside the box's extent on
   that axis; never the bottom) are cut into ``patches x patches`` patches. A patch whose corners all
   lie beyond the near plane contributes its exact projected area (the shoelace area of its projected
   corners, focal length 1) times the fraction of its projected bounding rectangle inside the image
   square ``[-tan(fov/2), tan(fov/2)]^2``, so a thin sliver at the image border counts with roughly
   its true area, as pixels do.
4. **Occlusion on the height map.** Patches are grouped into ``occlusion_patches^2`` blocks per face
   (1 by default; 2 sees the top of an apple over a shelf's edge, which one ray at the face's
   centroid misses; the grid env's ``env.occlusion_rays``, docs/visibility.md says why 1 stays the default);
   each block with a share of the image is tested once, at its in-view centroid: the camera -> point
   ray is marched over the grid (half-cell steps, like ``NavigationGrid.line_of_sight``) and is
   blocked where a cell's height (wall or furniture top) rises above the ray. The object's own
   footprint cells never block. Its receptacle's cells do, by default (``ignore_receptacle=False``):
   a ray that descends onto an object on a receptacle never passes below the receptacle's top, and
   one that climbs to it (a 0.9 m counter or a 1 m shelf seen from 0.87 m) is rightly blocked by
   the receptacle's edge; ignoring the receptacle, as ``line_of_sight`` does, measured 71 % instead
   of 92 % agreement on the either-visible pairs.
5. Visible when the unoccluded in-view area of all its boxes adds up to at least ``visible_fraction``
   of the image area (the segmentation rule's pixel fraction; mutual occlusion of an object's own
   parts is not modelled).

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


def _drawn_by_builder(house: House) -> bool:
    """True for procedural houses, whose objects the scene builder draws from ``object_parts``
    (AI2-THOR houses are meshes, even where their category names match)."""
    from pbrl.envs.houses.ai2thor_extraction import AI2THORHouse

    return not isinstance(house, AI2THORHouse)


def object_visual_tops(house: House) -> np.ndarray:
    """float32 [len(house.objects)]: the height of the top of what the scene builder draws for each
    object (``scene_builder.object_parts``), which can be well below its box top: a sofa's box reaches
    0.9 m, its back and arms 0.7 m. Objects of categories the procedural builder does not know (AI2-THOR
    meshes, unknown categories) keep their box top."""
    from pbrl.envs.houses.scene_builder import object_parts

    drawn = _drawn_by_builder(house)
    tops = np.empty(len(house.objects), np.float32)
    for j, ob in enumerate(house.objects):
        if drawn and ob.category in CATEGORIES:
            tops[j] = ob.position[2] + max(_part_top(kind, dims, pos) for kind, dims, pos, _ in object_parts(ob))
        else:
            tops[j] = ob.bbox_max[2]
    return tops


#: ``round_extent`` of the square with a round section's area (half side r·√π/2 = 0.886 r): closer to
#: segmentation than the bounding square on the poses a policy visits; not the default, because the
#: demo's cascade tuned for the default loses two sweep columns on it (docs/visibility.md, sessions 27-28)
EQUAL_AREA_EXTENT = math.sqrt(math.pi) / 2

#: the grid env's ``round_parts`` choices -> ``round_extent`` (``HouseTensors.round_extent``)
ROUND_PART_EXTENTS = {"bbox": 1.0, "equal_area": EQUAL_AREA_EXTENT}


def _part_box(kind: str, dims, pos, k: float = 1.0) -> tuple[np.ndarray, np.ndarray]:
    """Local-frame (centre, half extents) of the box that stands for one ``object_parts`` primitive:
    its bounding box, with the half extents across a round section (sphere, cylinder, capsule)
    ``k`` times its radius (1: the bounding box; :data:`EQUAL_AREA_EXTENT`: the equal-area square)."""
    if kind == "box":
        half = np.asarray(dims, np.float64)
    elif kind == "sphere":
        half = np.full(3, k * float(dims))
    elif kind == "cylinder_z":
        half = np.array([k * dims[0], k * dims[0], dims[1]], np.float64)
    elif kind == "capsule_x":
        half = np.array([dims[1] + k * dims[0], k * dims[0], k * dims[0]], np.float64)
    else:  # capsule_y
        half = np.array([k * dims[0], dims[1] + k * dims[0], k * dims[0]], np.float64)
    return np.asarray(pos, np.float64), half


def object_visual_parts(
    house: House, max_parts: int | None = None, round_extent: float = 1.0
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """World-frame boxes of the primitives the scene builder draws each object with
    (``scene_builder.object_parts``, turned by the object's yaw, a multiple of 90 degrees; round
    sections at ``round_extent`` of their radius, :func:`_part_box`).

    Returns lo, hi float32 [O, P, 3] and valid bool [O, P] (P = the most parts of any object, or
    ``max_parts``). Objects the procedural builder does not draw (AI2-THOR meshes, unknown
    categories) get one part: their box.
    """
    from pbrl.envs.houses.scene_builder import object_parts

    drawn = _drawn_by_builder(house)
    boxes = []
    for ob in house.objects:
        if not drawn or ob.category not in CATEGORIES:
            boxes.append([(ob.bbox_min, ob.bbox_max)])
            continue
        c, s = round(math.cos(ob.yaw)), round(math.sin(ob.yaw))
        base = np.asarray(ob.position, np.float64)
        mine = []
        for kind, dims, pos, _ in object_parts(ob):
            centre, half = _part_box(kind, dims, pos, round_extent)
            world = base + np.array([c * centre[0] - s * centre[1], s * centre[0] + c * centre[1], centre[2]])
            if s != 0:  # a quarter turn swaps the x and y extents
                half = half[[1, 0, 2]]
            mine.append((world - half, world + half))
        boxes.append(mine)
    p = max_parts or max((len(b) for b in boxes), default=1)
    lo = np.zeros((len(boxes), p, 3), np.float32)
    hi = np.zeros((len(boxes), p, 3), np.float32)
    valid = np.zeros((len(boxes), p), bool)
    for j, b in enumerate(boxes):
        for k, (a, z) in enumerate(b[:p]):
            lo[j, k], hi[j, k], valid[j, k] = a, z, True
    return lo, hi, valid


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


def _face_grids(lo: torch.Tensor, hi: torch.Tensor, cam: torch.Tensor, k: int):
    """Patch-corner grids of the camera-facing box faces of M boxes.

    Returns the grid points [M, 3, k+1, k+1, 3] (face a is perpendicular to axis a; the z face is
    the top only) and a face mask [M, 3].
    """
    m = lo.shape[0]
    g = torch.arange(k + 1, device=lo.device, dtype=lo.dtype) / k
    ext = hi - lo
    grids, masks = [], []
    for a in range(3):
        b, c = (a + 1) % 3, (a + 2) % 3
        if a == 2:
            face, mask = hi[:, 2], cam[:, 2] > hi[:, 2]
        else:
            below, above = cam[:, a] < lo[:, a], cam[:, a] > hi[:, a]
            face, mask = torch.where(below, lo[:, a], hi[:, a]), below | above
        grid = torch.empty(m, k + 1, k + 1, 3, device=lo.device, dtype=lo.dtype)
        grid[..., a] = face[:, None, None]
        grid[..., b] = lo[:, b, None, None] + g[None, :, None] * ext[:, b, None, None]
        grid[..., c] = lo[:, c, None, None] + g[None, None, :] * ext[:, c, None, None]
        grids.append(grid)
        masks.append(mask)
    return torch.stack(grids, 1), torch.stack(masks, 1)


def _corners(t: torch.Tensor) -> torch.Tensor:
    """[..., k+1, k+1] grid values -> [..., k, k, 4] values at each patch's corners (in order)."""
    return torch.stack([t[..., :-1, :-1], t[..., 1:, :-1], t[..., 1:, 1:], t[..., :-1, 1:]], -1)


def _occluded(
    ht: HouseTensors,
    env: torch.Tensor,
    cam: torch.Tensor,
    pts: torch.Tensor,
    ign_lo: torch.Tensor,
    ign_hi: torch.Tensor,
) -> torch.Tensor:
    """bool [R]: the ray cam [R, 3] -> pts [R, 3] of env ``env`` [R] passes below an obstacle top.

    The ray is sampled every half cell along its 2-D length (the end point excluded); cells whose
    square overlaps one of the 2-D boxes ``ign_lo/ign_hi`` [R, B, 2] never block.
    """
    r = pts.shape[0]
    if r == 0:
        return torch.zeros(0, dtype=torch.bool, device=pts.device)
    res = ht.resolution
    step = res * 0.5
    delta = pts - cam
    length = torch.linalg.norm(delta[:, :2], dim=-1)  # [R]
    # samples at step, 2*step, ... < length, flattened over the rays (no padding to the longest ray)
    count = torch.ceil(length / step).long().clamp(min=1) - 1
    ray = torch.repeat_interleave(torch.arange(r, device=pts.device), count)  # [S]
    if ray.numel() == 0:
        return torch.zeros(r, dtype=torch.bool, device=pts.device)
    start = torch.cumsum(count, 0) - count
    k = torch.arange(ray.numel(), device=pts.device) - start[ray] + 1
    t = k.to(pts.dtype) * step / length[ray].clamp(min=1e-6)
    c, d = cam[ray], delta[ray]
    col = torch.floor((c[:, 0] + t * d[:, 0]) / res).long()
    row = torch.floor((c[:, 1] + t * d[:, 1]) / res).long()
    z = c[:, 2] + t * d[:, 2]
    h, w = ht.heights.shape[1:]
    ok = (row >= 0) & (col >= 0) & (row < h) & (col < w)
    # cells overlapping an ignored box: col in [floor(lo.x / res), ceil(hi.x / res) - 1], same for rows
    c0, c1 = torch.floor(ign_lo[..., 0] / res).long()[ray], torch.ceil(ign_hi[..., 0] / res).long()[ray] - 1  # [S, B]
    r0, r1 = torch.floor(ign_lo[..., 1] / res).long()[ray], torch.ceil(ign_hi[..., 1] / res).long()[ray] - 1
    for b in range(ign_lo.shape[1]):
        ok &= ~((col >= c0[:, b]) & (col <= c1[:, b]) & (row >= r0[:, b]) & (row <= r1[:, b]))
    flat = (env[ray] * h + row.clamp(0, h - 1)) * w + col.clamp(0, w - 1)
    blocked = ok & (ht.heights.reshape(-1)[flat] > z)
    hits = torch.zeros(r, dtype=torch.int32, device=pts.device).index_add_(0, ray, blocked.int())
    return hits > 0


def geometric_visibility(
    ht: HouseTensors,
    pos: torch.Tensor,
    heading: torch.Tensor,
    horizon: torch.Tensor,
    *,
    camera_height: float,
    fov_degrees: float,
    visibility_distance: float,
    candidates: torch.Tensor | None = None,
    visible_fraction: float = 0.001,
    **kwargs,
) -> torch.Tensor:
    """bool [N, O]: objects that cover at least ``visible_fraction`` of the camera image, unoccluded,
    within ``visibility_distance`` (2-D, agent -> footprint) and valid (see the module docstring).

    ``pos`` [N, 2] agent positions (house frame), ``heading`` [N] yaw (rad), ``horizon`` [N] camera
    pitch (degrees, positive down); ``candidates`` bool [N, O] restricts the pairs tested; other
    keyword arguments go to :func:`visible_image_fraction`.
    """
    frac = visible_image_fraction(
        ht,
        pos,
        heading,
        horizon,
        camera_height=camera_height,
        fov_degrees=fov_degrees,
        visibility_distance=visibility_distance,
        candidates=candidates,
        **kwargs,
    )
    return (frac >= visible_fraction) & (frac > 0)


def visible_image_fraction(
    ht: HouseTensors,
    pos: torch.Tensor,
    heading: torch.Tensor,
    horizon: torch.Tensor,
    *,
    camera_height: float,
    fov_degrees: float,
    visibility_distance: float,
    candidates: torch.Tensor | None = None,
    visual_top: torch.Tensor | None = None,
    parts: tuple[torch.Tensor, torch.Tensor, torch.Tensor] | None = None,
    patches: int = 4,
    occlusion_patches: int = 1,
    ignore_receptacle: bool = False,
) -> torch.Tensor:
    """float [N, O]: the fraction of the camera image that each object's unoccluded shape covers; 0
    for pairs beyond ``visibility_distance``, invalid slots and non-``candidates``.

    The shape is, by preference: ``parts`` = (lo [N, O, P, 3], hi [N, O, P, 3], valid bool [N, O, P]),
    the boxes of the primitives the object is drawn with (:func:`object_visual_parts`; default
    ``ht.obj_part_lo/obj_part_hi/obj_part_valid`` when the house tensors carry them); else its box
    with the top lowered to ``visual_top`` [N, O] (:func:`object_visual_tops`; default
    ``ht.obj_visual_top``); else its box. Parts of one object add up (their mutual occlusion is not
    modelled).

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
    m_pairs = env.shape[0]
    olo, ohi = ht.obj_lo[env, obj], ht.obj_hi[env, obj]  # [M, 3]: the footprint never occludes its own object
    if parts is None and getattr(ht, "obj_part_valid", None) is not None:
        parts = (ht.obj_part_lo, ht.obj_part_hi, ht.obj_part_valid)
    if parts is not None:  # one row per (pair, part)
        plo, phi, pval = parts
        box_pair, part = pval[env, obj].nonzero().unbind(1)
        lo, hi = (
            plo[env[box_pair], obj[box_pair], part].to(olo.dtype),
            phi[env[box_pair], obj[box_pair], part].to(olo.dtype),
        )
    else:
        box_pair = torch.arange(m_pairs, device=dev)
        lo, hi = olo, ohi
        if visual_top is None:
            visual_top = getattr(ht, "obj_visual_top", None)
        if visual_top is not None:
            hi = torch.cat([hi[:, :2], torch.maximum(visual_top.to(hi.dtype)[env, obj], lo[:, 2])[:, None]], -1)
    benv = env[box_pair]
    cam = torch.cat([pos[benv], torch.full_like(pos[benv, :1], camera_height)], -1)  # [M, 3]
    rot = torch.stack(camera_frame(heading.to(lo.dtype)[benv], horizon.to(lo.dtype)[benv]), 1)  # [M, 3 (f, l, u), 3]
    tan = math.tan(math.radians(fov_degrees) / 2)
    kf, kc = int(patches), int(occlusion_patches)

    # --- cull boxes wholly outside one side of the frustum (most pairs within the distance are)
    sel = torch.tensor([[i >> 2 & 1, i >> 1 & 1, i & 1] for i in range(8)], device=dev, dtype=torch.bool)
    box_c = torch.where(sel[None], hi[:, None], lo[:, None]) - cam[:, None]  # [M, 8, 3]
    bc = box_c @ rot.transpose(1, 2)  # camera coords (x forward, y left, z up)
    x = bc[..., 0]
    keep = ~(
        (x <= NEAR).all(-1)
        | (bc[..., 1] > tan * x).all(-1)
        | (bc[..., 1] < -tan * x).all(-1)
        | (bc[..., 2] > tan * x).all(-1)
        | (bc[..., 2] < -tan * x).all(-1)
    )
    if not keep.all():
        box_pair, benv, lo, hi, cam, rot = box_pair[keep], benv[keep], lo[keep], hi[keep], cam[keep], rot[keep]
    m = box_pair.shape[0]
    if m == 0:
        return out

    # --- image area of each camera-facing patch inside the image square
    grid, fmask = _face_grids(lo, hi, cam, kf)  # [M, 3, kf+1, kf+1, 3]
    pc = ((grid - cam[:, None, None, None]).reshape(m, -1, 3) @ rot.transpose(1, 2)).reshape(grid.shape)
    xg = pc[..., 0]
    xs = xg.clamp(min=NEAR)
    iu, iv = _corners(pc[..., 1] / xs), _corners(pc[..., 2] / xs)  # image-plane coords [M, 3, kf, kf, 4]
    front = (_corners(xg) > NEAR).all(-1) & fmask[:, :, None, None]
    quad = 0.5 * (iu * iv.roll(-1, -1) - iu.roll(-1, -1) * iv).sum(-1).abs()  # projected area (shoelace)
    u0, u1 = iu.amin(-1), iu.amax(-1)
    v0, v1 = iv.amin(-1), iv.amax(-1)
    clipped = (u1.clamp(max=tan) - u0.clamp(min=-tan)).clamp(min=0) * (v1.clamp(max=tan) - v0.clamp(min=-tan)).clamp(
        min=0
    )
    frac = clipped / ((u1 - u0) * (v1 - v0)).clamp(min=1e-12)
    area = torch.where(front, quad * frac.clamp(max=1.0), torch.zeros_like(quad))  # [M, 3, kf, kf]
    centre = (grid[:, :, :-1, :-1] + grid[:, :, 1:, 1:]) / 2  # [M, 3, kf, kf, 3]

    # --- occlusion, once per block of patches with a share of the image, at its in-view centroid
    r = kf // kc
    blk_area = area.reshape(m, 3, kc, r, kc, r)
    blk_w = blk_area.sum((3, 5))  # [M, 3, kc, kc]
    blk_c = (centre.reshape(m, 3, kc, r, kc, r, 3) * blk_area[..., None]).sum((3, 5)) / blk_w.clamp(min=1e-12)[
        ..., None
    ]
    blk_w = blk_w.reshape(m, -1)
    blk_c = blk_c.reshape(m, -1, 3)
    live = (blk_w > 0).nonzero()
    if live.shape[0]:
        m_idx, p_idx = live[:, 0], live[:, 1]
        pr = box_pair[m_idx]
        ign_lo, ign_hi = [olo[pr, None, :2]], [ohi[pr, None, :2]]
        if ignore_receptacle:
            pe, par = env[pr], ht.obj_parent[env[pr], obj[pr]]
            has, pp = par >= 0, par.clamp(min=0)
            rlo, rhi = ht.obj_lo[pe, pp, :2], ht.obj_hi[pe, pp, :2]
            rlo = torch.where(has[:, None], rlo, torch.full_like(rlo, 1e6))  # no receptacle: an empty (finite) box
            rhi = torch.where(has[:, None], rhi, torch.full_like(rhi, -1e6))
            ign_lo.append(rlo[:, None])
            ign_hi.append(rhi[:, None])
        occ = _occluded(ht, benv[m_idx], cam[m_idx], blk_c[m_idx, p_idx], torch.cat(ign_lo, 1), torch.cat(ign_hi, 1))
        blk_w = blk_w.clone()
        blk_w[m_idx[occ], p_idx[occ]] = 0.0
    total = torch.zeros(m_pairs, dtype=blk_w.dtype, device=dev).index_add_(0, box_pair, blk_w.sum(-1))
    out[env, obj] = total / (2 * tan) ** 2
    return out
