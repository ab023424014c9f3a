"""Geometric against segmentation visibility at the poses a policy visits (tests/envs/test_visibility_agreement.py
draws random poses instead).

The grid table's uniform-row episodes (``pbrl eval`` ``episodes.jsonl``, replayed: house, start, goal)
run in the SAPIEN env under the policy; a grid env in the same house takes the same actions, so both
stand at the same pose every step, and their ``visible`` flags are compared per (step, instance).

    .venv/bin/python scripts/visibility_along_trajectories.py CHECKPOINT GRID_EPISODES_JSONL [EPISODES]
"""

from __future__ import annotations

import os
import statistics
import sys

os.environ.setdefault("MS_RENDERER_LOG_LEVEL", "error")

import torch  # noqa: E402
from torchrl.envs.utils import ExplorationType, set_exploration_type, step_mdp  # noqa: E402

from pbrl.envs.torchrl_env import make_env  # noqa: E402
from pbrl.evaluation.evaluate import EnvPool, load_replay  # noqa: E402
from pbrl.evaluation.rollout import task_rules, with_fixed_weights  # noqa: E402
from pbrl.training.checkpoint import load_policy  # noqa: E402


def main(checkpoint: str, table: str, episodes: int = 50) -> None:
    torch.set_num_threads(1)
    bundle = load_policy(checkpoint)
    k = len(bundle.objectives)
    preset, starts = load_replay(table, episodes, bundle.task)
    max_steps = int(bundle.config["env"]["max_steps"])
    house = {"preset": preset, "split": "val"}
    pool = EnvPool({"backend": "sapien", "max_steps": max_steps, "house": house, "resolution": 64}, 1, 1, episodes)
    env = with_fixed_weights(pool.for_checkpoint(bundle), torch.full((k,), 1.0 / k))
    grid = make_env(
        {
            "task": bundle.task,
            "backend": "grid",
            "obs_mode": "state",
            "num_envs": 1,
            "max_steps": max_steps,
            "house": house,
            "reward_weights": {"mode": "none"},
        }
    )
    policy = bundle.actor_critic.get_policy_operator()
    sap, geo = task_rules(env), task_rules(grid)
    n = {"steps": 0, "either": 0, "segmentation only": 0, "geometric only": 0, "goal either": 0, "goal seg only": 0}
    cats: dict[str, int] = {}
    dists: list[float] = []
    geo_cats: dict[str, int] = {}
    geo_dists: list[float] = []
    horizons: dict[int, int] = {}
    torch.manual_seed(0)
    with set_exploration_type(ExplorationType.RANDOM), torch.no_grad():
        for opt in starts:
            td, gtd = env.reset(options=opt), grid.reset(options=opt)
            for _ in range(max_steps):
                td = policy(td)
                gtd["action"] = td["action"].clone()
                nxt, gnxt = env.step(td), grid.step(gtd)
                if not (torch.allclose(sap.pos, geo.pos) and torch.equal(sap.heading_idx, geo.heading_idx)):
                    raise RuntimeError("the two envs' poses diverged: not the same house or start")
                o = min(sap.visible.shape[1], geo.visible.shape[1])  # object slots (padding may differ)
                # the grid env tests only the objects object exploration counts (its candidates);
                # the segmentation rule flags every object, so compare on the grid's candidates
                counted = geo.explored_objects()[0][:o]
                s = (sap.visible[0] & sap.ht.obj_valid[0])[:o] & counted
                g = (geo.visible[0] & geo.ht.obj_valid[0])[:o] & counted
                n["steps"] += 1
                n["either"] += int((s | g).sum())
                n["segmentation only"] += int((s & ~g).sum())
                n["geometric only"] += int((g & ~s).sum())
                if hasattr(sap, "goal_mask"):
                    goal = sap.goal_mask()[0][:o]
                    n["goal either"] += int(((s | g) & goal).sum())
                    n["goal seg only"] += int((s & ~g & goal).sum())
                for j in (g & ~s).nonzero().flatten().tolist():
                    name = sap.houses[0].objects[j].category
                    geo_cats[name] = geo_cats.get(name, 0) + 1
                    geo_dists.append(float(sap.agent_box_distance()[0, j]))
                for j in (s & ~g).nonzero().flatten().tolist():
                    name = sap.houses[0].objects[j].category
                    cats[name] = cats.get(name, 0) + 1
                    dists.append(float(sap.agent_box_distance()[0, j]))
                    h = int(sap.horizon[0])
                    horizons[h] = horizons.get(h, 0) + 1
                if nxt["next", "done"].any():
                    break
                td, gtd = step_mdp(nxt), step_mdp(gnxt)
    print(f"{episodes} replayed episodes, {n['steps']} steps: {n}")
    print(
        "agreement over the pairs either calls visible: %.3f"
        % (1 - (n["segmentation only"] + n["geometric only"]) / max(n["either"], 1))
    )
    print("segmentation only, by category:", dict(sorted(cats.items(), key=lambda kv: -kv[1])))
    if dists:
        print(
            f"segmentation only: agent-box distance median {statistics.median(dists):.2f} m; by camera horizon {horizons}"
        )
    if geo_dists:
        print(
            "geometric only, by category:",
            dict(sorted(geo_cats.items(), key=lambda kv: -kv[1])),
            f"agent-box distance median {statistics.median(geo_dists):.2f} m",
        )
    env.close()
    grid.close()


if __name__ == "__main__":
    main(sys.argv[1], sys.argv[2], int(sys.argv[3]) if len(sys.argv) > 3 else 50)
