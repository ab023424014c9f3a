"""Roll one episode in a generated house and write what a person looks at: a top-down map with
the agent's path, a video of its camera view, the house JSON, and the episode's sub-rewards."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import torch
from tqdm import tqdm

from pbrl.configs import to_plain
from pbrl.envs.houses import generate_house
from pbrl.envs.houses.topdown_map import save_top_down


def write_video(frames: list[np.ndarray], path: Path, fps: int = 8) -> Path:
    import imageio.v2 as imageio

    if path.suffix == ".gif":
        imageio.mimsave(path, frames, duration=1 / fps, loop=0)
    else:
        with imageio.get_writer(path, fps=fps, codec="libx264", quality=7, macro_block_size=8) as w:
            for f in frames:
                w.append_data(f)
    return path


def check_tour_config(cfg: dict, task_ids) -> None:
    """The render-house config's values, with the key named; ``house.seed`` must lie in ``house.split``
    of the preset (``house.split=null``: any seed). Reads and writes nothing."""
    from pbrl.configs.checks import check_number, check_writable
    from pbrl.envs.houses.presets import get_preset

    if cfg["task"] not in task_ids:
        raise ValueError(f"unknown task {cfg['task']!r}; known tasks: {sorted(task_ids)}")
    if cfg["agent"] not in ("scripted", "random"):
        raise ValueError(f"unknown agent {cfg['agent']!r}; choose 'scripted' or 'random'")
    if cfg["video_format"] not in ("mp4", "gif"):
        raise ValueError(f"video_format must be 'mp4' or 'gif', got {cfg['video_format']!r}")

    check_number(cfg, "random_prob", float, 0.0, 1.0)
    check_number(cfg, "resolution", int, 8, 2048)
    check_number(cfg, "max_steps", int, 1)
    check_number(cfg, "seed", int, 0)
    seed = check_number(cfg, "house.seed", int, 0)
    preset = get_preset(str(cfg["house"]["preset"]))
    if cfg["house"].get("split") is not None:
        seeds = preset.seeds(str(cfg["house"]["split"]))
        if seed not in seeds:
            raise ValueError(
                f"house.seed={seed} is not in the {preset.name} {cfg['house']['split']!r} split (seeds "
                f"{seeds.start}..{seeds.stop - 1}); pick a seed there, another house.split, "
                "or house.split=null for any seed"
            )
    check_writable(cfg["out_dir"], "out_dir", directory=True)


def render_house_tour(cfg: dict) -> dict:
    """Check ``cfg`` (``pbrl/configs/render_house.yaml``'s keys), roll one episode, write its files into
    ``out_dir``; returns the episode summary and the written paths."""
    import gymnasium as gym

    from pbrl.envs import TASK_IDS
    from pbrl.envs.scripted import GreedyGeodesicAgent
    from pbrl.envs.tasks import EPISODE_METRICS

    cfg = to_plain(cfg)
    check_tour_config(cfg, TASK_IDS)  # everything, before a folder is made or a house generated
    out = Path(cfg["out_dir"])
    out.mkdir(parents=True, exist_ok=True)
    house = generate_house(int(cfg["house"]["seed"]), cfg["house"]["preset"])
    env = gym.make(
        TASK_IDS[cfg["task"]],
        houses=[house],
        house_preset=cfg["house"]["preset"],
        obs_mode="rgb",
        resolution=int(cfg["resolution"]),
        max_steps=int(cfg["max_steps"]),
    ).unwrapped
    obs, info = env.reset(seed=int(cfg["seed"]))
    agent = GreedyGeodesicAgent(env, random_prob=float(cfg["random_prob"]), seed=int(cfg["seed"]))
    gen = torch.Generator().manual_seed(int(cfg["seed"]))
    frames = [obs["rgb"][0].numpy().copy()]
    path = [env.pos[0].numpy().copy()]
    totals = torch.zeros(len(env.OBJECTIVES))
    task_return = 0.0
    with tqdm(total=int(cfg["max_steps"]), desc="rollout", unit="step") as bar:
        while True:
            a = agent.act() if cfg["agent"] == "scripted" else torch.randint(0, 6, (1,), generator=gen)
            obs, _, term, trunc, info = env.step(a)
            frames.append(obs["rgb"][0].numpy().copy())
            path.append(env.pos[0].numpy().copy())
            totals += info["sub_rewards"][0].cpu()
            task_return += float(info["task_reward"][0])
            bar.update(1)
            if bool(term[0] or trunc[0]):
                break
    goal = env.target_categories[int(obs["goal"][0])] if "goal" in obs else None
    metrics = {k: float(info[k][0]) for k in EPISODE_METRICS[cfg["task"]] if k in info}
    summary = {
        "task": cfg["task"],
        "house": {"preset": house.preset, "seed": house.seed, "rooms": len(house.rooms), "objects": len(house.objects)},
        "goal": goal,
        "metrics": metrics,
        "task_return": task_return,
        "sub_rewards": dict(zip(env.OBJECTIVES, [round(float(v), 4) for v in totals])),
    }
    title = f"{house.preset} house {house.seed} · {cfg['task']}" + (f" · goal {goal}" if goal else "")
    files = {
        "map": save_top_down(
            house, out / "top_down.png", paths={f"{cfg['agent']} agent": np.asarray(path)}, title=title, highlight=goal
        ),
        "video": write_video(frames, out / f"agent_view.{cfg['video_format']}"),
        "house": out / "house.json",
        "summary": out / "summary.json",
    }
    house.to_json(files["house"])
    files["summary"].write_text(json.dumps(summary, indent=1))
    env.close()
    return {"summary": summary, "files": {k: str(v) for k, v in files.items()}}
