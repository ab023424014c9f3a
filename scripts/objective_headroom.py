"""How far apart the time, safety and object-exploration rows could be, at best: an oracle on the grid.

For ObjectNav episodes of a house preset's validation houses (goal category and start cell drawn as
the env draws them), the path that minimises ``steps + lam * (safety penalty summed over the
steps)`` is planned on the grid for several ``lam``: ``lam`` near 0 is the time row's best path
(shortest, the safest of the shortest), large ``lam`` the safety row's. The table says how much
safety penalty any detour can avoid and how many steps it costs. If the best possible gain is small,
no policy can make the safety row's column differ from the time row's: the objectives are one here.

The penalty is the env's (``objectives.safety``): ``safety_scale * c`` per step where ``c``, the
unreachable cells of the 13x13 window, exceeds the threshold; none within ``safety_target_radius``
of a goal instance. Paths are 8-connected on the 0.05 m grid (4 steps per metre, turns not
counted), the window is counted at each cell's centre, and the script checks that count against
the env's own (``NavigationRules.unreachable_in_window``) on sampled cells.

Where the K+1 rows sit on that curve (``--scales``, ``--gamma``): a row trades a step for
``w_time * s_time * |time_penalty| + 10 (1 - gamma)`` of training reward (its time penalty and the
discount of the +10 of success) and a unit of raw safety penalty for ``w_safety * s_safety``, so its
``lam`` is their ratio. When every row's ``lam`` lies where the curve is flat, no optimal policy
separates the time and safety rows, whatever the houses allow at other ``lam``.

Object exploration: for each episode, the target instances that a path to the goal region sees
(a cell within 1 m with a line of sight, ``visible_goal_cells``) when it may detour by 0.25, 1, 2 or 4
m, one instance per detour: how much object exploration a row could gain and at what cost.

    .venv/bin/python scripts/objective_headroom.py [--preset small] [--houses 20] [--episodes 5]
"""

from __future__ import annotations

import argparse
import time

import numpy as np
import torch
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import dijkstra

from pbrl.envs.houses import generate_house
from pbrl.envs.houses.generator import visible_goal_cells
from pbrl.envs.houses.presets import get_preset
from pbrl.envs.tasks.house_tensors import (
    DistanceFieldCache,
    pose_cost_to_go,
    pose_graph,
    safety_penalty_raster,
    unreachable_window_counts,
)
from pbrl.envs.tasks.objectives import OBJECTNAV_OBJECTIVES, ObjectiveConfig
from pbrl.envs.tasks.objectnav import TASK_SUCCESS_REWARD, ObjectNavRules
from pbrl.evaluation.table import default_nu, prioritized_weights

STEPS_PER_METRE = 4.0  # MoveAhead is 0.25 m
SUCCESS_DISTANCE = 1.0


def check_against_env(house, counts: np.ndarray, cfg: ObjectiveConfig, rng, n: int = 200) -> None:
    """The window count at sampled cell centres equals the env rules' own computation."""
    rules = ObjectNavRules(1, "cpu", target_categories=house.target_categories, objectives=cfg)
    rules.set_house(0, house)
    cells = np.argwhere(house.grid.reachable)
    pick = cells[rng.choice(len(cells), size=min(n, len(cells)), replace=False)]
    res = house.grid.resolution
    for r, c in pick:
        rules.pos = torch.tensor([[(c + 0.5) * res, (r + 0.5) * res]], dtype=torch.float32)
        env_count = int(rules.unreachable_in_window()[0])
        if env_count != counts[r, c]:
            raise AssertionError(f"house {house.seed} cell {(r, c)}: window count {counts[r, c]} vs env {env_count}")


def object_detours(house, field: np.ndarray, start, instance_fields: list) -> np.ndarray:
    """metres [I]: for each target instance, how much longer the shortest path from ``start`` to the
    goal region is when it passes a cell that sees the instance within 1 m (inf: never; 0: on the way)."""
    from_start = house.grid.distance_field(_cell_mask(house.grid.shape, start))
    direct = field[start[0], start[1]]
    return np.asarray([np.min(from_start + f) - direct for f in instance_fields])


def _cell_mask(shape, cell) -> np.ndarray:
    m = np.zeros(shape, bool)
    m[cell[0], cell[1]] = True
    return m


def _room_of(house, cells: np.ndarray) -> np.ndarray:
    """int [n]: the room whose floor holds each (row, col) cell's centre (-1: none)."""
    res = house.grid.resolution
    x, y = (cells[:, 1] + 0.5) * res, (cells[:, 0] + 0.5) * res
    out = -np.ones(len(cells), np.int64)
    for room in house.rooms:
        out[(x >= room.x0) & (x < room.x1) & (y >= room.y0) & (y < room.y1)] = room.id
    return out


def plan(graph: csr_matrix, lengths: np.ndarray, edge_pen: np.ndarray, lam: float, goal: np.ndarray, starts):
    """Steps and summed penalty of the path from each start (graph index) to the goal region that
    minimises steps + lam * penalty."""
    g = csr_matrix((lengths * STEPS_PER_METRE * (1.0 + lam * edge_pen), graph.indices, graph.indptr), shape=graph.shape)
    _, pred, _ = dijkstra(g, directed=False, indices=goal, min_only=True, return_predecessors=True)
    out = []
    for s in starts:
        steps = penalty = 0.0
        a = s
        while pred[a] >= 0:
            b = pred[a]
            lo, hi = g.indptr[a], g.indptr[a + 1]
            e = lo + int(np.nonzero(g.indices[lo:hi] == b)[0][0])
            steps += lengths[e] * STEPS_PER_METRE
            penalty += lengths[e] * STEPS_PER_METRE * edge_pen[e]
            a = b
        out.append((steps, penalty))
    return np.asarray(out)


def plan_with_turns(poses, pose_pen: np.ndarray, lam: float, goal: np.ndarray, start: int) -> tuple[float, float]:
    """``--turns``: steps and summed penalty of the walk from pose ``start`` to the goal poses that
    minimises steps + lam * penalty with the env's actions (``house_tensors.pose_graph``: a turn pays
    the penalty where it stands, a MoveAhead that of the cell it ends in)."""
    src, dst = poses
    n = len(pose_pen)
    cost = 1.0 + lam * pose_pen[dst]
    to_go = pose_cost_to_go(src, dst, cost, goal, n)
    fwd = csr_matrix((cost, (src, dst)), shape=(n, n))
    at_goal = np.zeros(n, bool)
    at_goal[goal] = True
    pose, steps, penalty = start, 0, 0.0
    while not at_goal[pose] and steps < 500:
        nb = fwd.indices[fwd.indptr[pose] : fwd.indptr[pose + 1]]
        pose = nb[np.argmin(fwd.data[fwd.indptr[pose] : fwd.indptr[pose + 1]] + to_go[nb])]
        steps, penalty = steps + 1, penalty + pose_pen[pose]
    return float(steps), float(penalty)


def row_lambdas(scales: dict, gamma: float, cfg: ObjectiveConfig, nu: float) -> list[tuple[str, float]]:
    """(row, lam) of the K+1 table's rows: the safety-per-step exchange rate each row is trained at."""
    out = []
    for name, wv in prioritized_weights(OBJECTNAV_OBJECTIVES, nu):
        w = dict(zip(OBJECTNAV_OBJECTIVES, wv))
        step = w["time_efficiency"] * scales["time_efficiency"] * abs(cfg.time_penalty) + TASK_SUCCESS_REWARD * (
            1 - gamma
        )
        out.append((name or "uniform", w["safety"] * scales["safety"] / step))
    return out


def cpu_quick_scales() -> tuple[float, float, float]:
    """(time scale, safety scale, gamma) of ``experiment=cpu_quick``, read from its config."""
    from omegaconf import OmegaConf

    from pbrl.commands.common import load_config

    algo = OmegaConf.to_container(load_config("train", ["experiment=cpu_quick"]).algo, resolve=True)
    s = algo["objective_scales"]
    return float(s["time_efficiency"]), float(s["safety"]), float(algo["gamma"])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--preset", default="small")
    ap.add_argument("--houses", type=int, default=20)
    ap.add_argument("--episodes", type=int, default=5, help="per house")
    ap.add_argument("--lams", type=float, nargs="+", default=[1e-3, 1.0, 3.0, 10.0, 30.0, 100.0])
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument(
        "--cross-room",
        action="store_true",
        help="only episodes whose start is in another room than every goal instance",
    )
    ap.add_argument(
        "--scales",
        type=float,
        nargs=2,
        default=None,
        metavar=("TIME", "SAFETY"),
        help="training scales of time efficiency and safety (algo.objective_scales; default: cpu_quick's)",
    )
    ap.add_argument("--gamma", type=float, default=None, help="default: cpu_quick's algo.gamma")
    ap.add_argument(
        "--turns",
        action="store_true",
        help="plan with the env's actions (30-degree turns, 0.25 m MoveAheads) from a drawn start heading: "
        "turns count as steps and pay the penalty where the agent stands",
    )
    args = ap.parse_args()
    time_scale, safety_scale, gamma = cpu_quick_scales()
    args.scales = args.scales or [time_scale, safety_scale]
    args.gamma = gamma if args.gamma is None else args.gamma
    cfg = ObjectiveConfig()
    preset = get_preset(args.preset)
    rng = np.random.RandomState(args.seed)
    cache = DistanceFieldCache()
    results = {lam: [] for lam in args.lams}
    detours = []  # (detour per target instance [m], target instances in the house) per episode
    t0 = time.perf_counter()
    for seed in list(preset.seeds("val"))[: args.houses]:
        house = generate_house(seed, preset)
        grid = house.grid
        counts = unreachable_window_counts(grid.reachable, grid.resolution, cfg)
        check_against_env(house, counts, cfg, rng, n=50)
        graph, idx = grid._reachable_graph()
        graph = graph.tocsr()
        graph.sort_indices()
        lengths = graph.data.copy()
        cells = np.argwhere(grid.reachable)  # graph index -> (row, col)
        poses = pose_graph(grid, 0.25, 30.0) if args.turns else None  # pose = graph index * headings + heading
        present = house.present_target_categories()
        # per target instance: the distance field of the cells that see it within 1 m, masked to them
        # being the detour's turning point (+inf elsewhere) once the goal field is added
        seen_from = [visible_goal_cells(house, ob, SUCCESS_DISTANCE) for ob in house.targets()]
        n_total = len(seen_from)
        for _ in range(args.episodes):
            category = present[rng.randint(len(present))]
            field, ok = cache.to_category_with_starts(house, category, SUCCESS_DISTANCE)
            if args.cross_room:
                ok = ok[~np.isin(_room_of(house, ok), [ob.room_id for ob in house.targets(category)])]
                if len(ok) == 0:
                    continue
            start = ok[rng.randint(len(ok))]
            pen = safety_penalty_raster(house, category, cfg)
            node_pen = pen[cells[:, 0], cells[:, 1]]
            rows = np.repeat(np.arange(graph.shape[0]), np.diff(graph.indptr))
            edge_pen = (node_pen[rows] + node_pen[graph.indices]) / 2  # the mean of the edge's two cells
            goal = idx[(field == 0) & grid.reachable]
            if args.turns:
                src, dst, _, headings = poses
                pose_pen = np.repeat(node_pen, headings)
                goal_poses = (goal[:, None] * headings + np.arange(headings)).ravel()
                start_pose = idx[start[0], start[1]] * headings + rng.randint(headings)
                for lam in args.lams:
                    results[lam].append(plan_with_turns((src, dst), pose_pen, lam, goal_poses, start_pose))
            else:
                for lam in args.lams:
                    results[lam].append(plan(graph, lengths, edge_pen, lam, goal, [idx[start[0], start[1]]])[0])
            fields = [np.where(m, field, np.inf) for m in seen_from]
            detours.append((object_detours(house, field, start, fields), n_total))
    n = len(results[args.lams[0]])
    print(
        f"preset {args.preset}: {args.houses} validation houses x {args.episodes} episodes"
        f"{' (cross-room only)' if args.cross_room else ''} = {n}{', turns counted' if args.turns else ''}; "
        f"window counts checked against the env on 50 cells per house; {time.perf_counter() - t0:.0f} s"
    )
    base = np.asarray(results[args.lams[0]])
    print(f"\n{'lam':>7} {'steps':>7} {'+steps':>7} {'safety sum':>11} {'avoided':>8} {'penalised':>10}")
    for lam in args.lams:
        r = np.asarray(results[lam])
        print(
            f"{lam:>7g} {r[:, 0].mean():>7.1f} {(r[:, 0] - base[:, 0]).mean():>+7.1f} {-r[:, 1].mean():>11.3f} "
            f"{(base[:, 1] - r[:, 1]).mean() / max(base[:, 1].mean(), 1e-9):>8.0%} {(r[:, 1] > 0).mean():>10.0%}"
        )
    rows = row_lambdas(
        {"time_efficiency": args.scales[0], "safety": args.scales[1]}, args.gamma, cfg, default_nu("objectnav")
    )
    print(
        f"K+1 rows' lam at scales time {args.scales[0]:g}, safety {args.scales[1]:g}, gamma {args.gamma:g}: "
        + ", ".join(f"{name} {lam:.2f}" for name, lam in rows)
    )

    print(
        "\nObject exploration: target instances seen (within 1 m, line of sight) on the way to the goal, by the "
        "detour allowed (one instance per detour, so a lower bound on what a longer tour collects)"
    )
    print(f"{'detour m':>9} {'+steps':>7} {'instances':>10} {'reward (4 / n each)':>20}")
    for budget in (0.25, 1.0, 2.0, 4.0):
        k = np.asarray([(d <= budget).sum() for d, _ in detours], np.float64)
        value = np.asarray([4.0 * (d <= budget).sum() / n for d, n in detours])
        print(f"{budget:>9g} {budget * STEPS_PER_METRE:>+7.0f} {k.mean():>10.2f} {value.mean():>20.2f}")
    print(f"target instances per house, mean: {np.mean([n for _, n in detours]):.1f}")


if __name__ == "__main__":
    main()
