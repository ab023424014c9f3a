"""``pbrl eval`` end to end on a small real env (scripted policy, real checkpoints), and its errors."""

import csv
import json

import pytest

from pbrl.cli import main

SMALL = ["env.house.preset=small", "env.resolution=32", "env.max_steps=12"]


def test_scripted_end_to_end_writes_table_episodes_and_paths(tmp_path, capsys):
    out = tmp_path / "eval"
    assert (
        main(
            [
                "eval",
                "policy=scripted",
                "episodes=2",
                *SMALL,
                f"out_dir={out}",
                "plots=[paths]",
                "paths.video_format=gif",
            ]
        )
        == 0
    )
    printed = capsys.readouterr().out
    md = (out / "table.md").read_text()
    assert md in printed  # the Markdown table is printed
    assert len([line for line in md.splitlines() if line.startswith("| ")]) == 1 + 6  # header + K+1 rows
    rows = list(csv.DictReader((out / "table.csv").open()))
    assert [r["prioritized"] for r in rows] == [
        "",
        "time_efficiency",
        "path_efficiency",
        "house_exploration",
        "object_exploration",
        "safety",
    ]
    assert rows[1]["reward_weights"] == "0.5 0.125 0.125 0.125 0.125"  # ν = 4 (ObjectNav default)
    episodes = [json.loads(line) for line in (out / "episodes.jsonl").read_text().splitlines()]
    assert len(episodes) == 12 and not (out / "episodes.jsonl.partial").exists()
    by_row = {}
    for e in episodes:
        by_row.setdefault(e["prioritized"], []).append((e["seed"], e["house"]["seed"], e["goal"]))
    assert len(set(map(tuple, by_row.values()))) == 1  # every row ran the same episodes
    # the scripted agent ignores w: identical rows, so no objective is "best when prioritised"
    result = json.loads(printed[printed.index("{\n") :])
    assert result["promptability"] == {"scripted": "0/5"}
    # ... and no prompt changed any episode: the same episodes, the same seeded scripted moves
    assert [r["changed"] for r in result["rows"]] == [None, 0, 0, 0, 0, 0]
    assert "Episodes the prompt changed (scripted; against the uniform row's same episode" in md
    assert "Time Efficiency 0/2, Path Efficiency 0/2" in md
    assert (out / "paths.png").stat().st_size > 0 and (out / "paths_safety.gif").stat().st_size > 0
    drawn = json.loads((out / "paths.json").read_text())
    assert [e["prioritized"] for e in drawn] == [None, *[r["prioritized"] for r in rows[1:]]]

    # replay=: the paths figure shows the replayed table's first episode (same house, start, and here,
    # the same env and seeds, the same steps); paths.seed cannot then choose another
    again = tmp_path / "again"
    replay = [f"replay={out / 'episodes.jsonl'}", "episodes=1", "plots=[paths]", "paths.video=false"]
    assert main(["eval", "policy=scripted", *SMALL, f"out_dir={again}", *replay]) == 0
    first = next(e for e in episodes if e["prioritized"] is None)
    (uniform, *_) = json.loads((again / "paths.json").read_text())
    assert (uniform["house"], uniform["start"], uniform["goal"]) == (first["house"], first["start"], first["goal"])
    assert (uniform["steps"], uniform["sub_rewards"]) == (first["steps"], first["sub_rewards"])
    with pytest.raises(ValueError, match="paths.seed=3 with replay=: the paths episode is the replayed table's first"):
        main(["eval", "policy=scripted", *SMALL, f"out_dir={tmp_path / 'bad'}", *replay, "paths.seed=3"])


@pytest.mark.parametrize(
    "args,message",
    [
        (["policy=scripted", "nu=0"], "nu .* must be a finite number > 0"),
        (["policy=scripted", "nu=-3"], "nu .* must be a finite number > 0"),
        (
            ["policy=scripted", "plots=[pareto]", "pareto.pairs=[[time_efficiency,speed]]"],
            "unknown objective 'speed' in Pareto pair",
        ),
        (
            ["policy=scripted", "task=fleenav", "plots=[sweep]", "sweep.objectives=[path_efficiency]"],
            "unknown objective 'path_efficiency' in sweep.objectives",
        ),
        (["policy=ours"], "policy=ours needs checkpoint=PATH"),
        (["policy=scripted", "plots=[heatmap]"], r"unknown plot\(s\) \['heatmap'\]"),
        (["checkpoint=/nonexistent/last.pt"], "checkpoint /nonexistent/last.pt does not exist"),
        (["policy=scripted", "processes=0"], "processes must be an integer >= 1 or auto, got 0"),
        (["policy=random", "processes=2", "workers=2"], "processes > 1 shares episodes out .* choose one"),
    ],
)
def test_bad_input_is_a_clear_error_and_keeps_old_results(tmp_path, args, message):
    out = tmp_path / "eval"
    out.mkdir()
    (out / "table.md").write_text("an earlier table")
    with pytest.raises((ValueError, FileNotFoundError), match=message):
        main(["eval", *args, *SMALL, f"out_dir={out}"])
    assert (
        sorted(p.name for p in out.iterdir()) == ["table.md"] and (out / "table.md").read_text() == "an earlier table"
    )


GRID_UNTRAINED = [
    "policy=untrained",
    "task=objectnav",
    "env.backend=grid",
    "env.obs_mode=state",
    "env.house.preset=small",
    "env.max_steps=10",
    "+model.visual_encoder.name=state_mlp",
    "+model.weight_encoder.name=raw",
    "+model.recurrent.hidden_size=16",
]


def test_processes_give_the_episodes_of_one_process(tmp_path):
    """``processes=2`` shares each run's env batches out to a helper process: the table, the sweep and a
    replay (one env per batch, each episode its own reset options) are those of one process, byte for
    byte, whichever process ran each batch."""
    table = ["episodes=5", "env.num_envs=2", "plots=[sweep]", "sweep.points=2", "sweep.episodes=3"]
    for n in (1, 2):
        assert main(["eval", *GRID_UNTRAINED, *table, f"processes={n}", f"out_dir={tmp_path / f't{n}'}"]) == 0
    for name in ("episodes.jsonl", "sweep.json", "table.md"):
        assert (tmp_path / "t1" / name).read_bytes() == (tmp_path / "t2" / name).read_bytes(), name
    sweep = json.loads((tmp_path / "t1" / "sweep.json").read_text())
    assert set(sweep["slope"]) == set(sweep["objectives"])  # each swept objective's paired trend, with its s.e.
    replay = [f"replay={tmp_path / 't1' / 'episodes.jsonl'}", "episodes=3", "env.num_envs=1"]
    for n in (1, 2):
        assert main(["eval", *GRID_UNTRAINED, *replay, f"processes={n}", f"out_dir={tmp_path / f'r{n}'}"]) == 0
    ran = [json.loads(line) for line in (tmp_path / "r2" / "episodes.jsonl").read_text().splitlines()]
    replayed = [json.loads(line) for line in (tmp_path / "t1" / "episodes.jsonl").read_text().splitlines()][:3]
    assert [(e["house"], e["start"], e["goal"]) for e in ran[:3]] == [
        (e["house"], e["start"], e["goal"]) for e in replayed
    ]
    assert (tmp_path / "r1" / "episodes.jsonl").read_bytes() == (tmp_path / "r2" / "episodes.jsonl").read_bytes()


def test_batch_units_cover_a_run_in_whole_batches():
    from pbrl.evaluation.processes import batch_units

    assert batch_units(5, 2) == [(0, 2), (2, 2), (4, 1)]
    assert batch_units(500, 256) == [(0, 256), (256, 244)]
    assert batch_units(3, 1) == [(0, 1), (1, 1), (2, 1)]


def _checkpoint(path, task, baseline=None, objective=0, model=None):
    """An untrained policy saved as training saves it (baselines: fixed w, no weight input). Baselines
    share one architecture, so ``model`` may be reused between them."""
    from pbrl.training.checkpoint import save_checkpoint
    from pbrl.training.config import apply_baseline
    from pbrl.training.env_factory import build_actor_critic

    config = {
        "env": {"task": task, "resolution": 32, "max_steps": 12, "house": {"preset": "small"}},
        "model": {},
        "baseline": {"name": baseline or "promptable", "objective": objective},
        "nu": 3,
    }
    config = apply_baseline(config, 5 if task == "objectnav" else 3)
    model = model if model is not None else build_actor_critic(config)[0]
    return save_checkpoint(path, model=model, optimizer=None, counters={"frames": 0}, config=config), model


def test_checkpoint_for_another_task(tmp_path):
    ckpt, _ = _checkpoint(tmp_path / "flee.pt", "fleenav")
    with pytest.raises(ValueError, match=r"flee.pt is a fleenav policy .* but this evaluation is task=objectnav"):
        main(["eval", f"checkpoint={ckpt}", "task=objectnav", *SMALL, f"out_dir={tmp_path / 'eval'}"])
    assert not (tmp_path / "eval").exists()


@pytest.mark.slow
def test_checkpoints_with_baselines_end_to_end(tmp_path, capsys):
    """Saved checkpoints through load_policy: ours (K+1 rows), EmbCLIP (1 row), Prioritized EmbCLIP (K rows,
    given out of order: each checkpoint's own baseline.objective decides its row)."""
    ours, _ = _checkpoint(tmp_path / "ours.pt", "fleenav")
    embclip, model = _checkpoint(tmp_path / "embclip.pt", "fleenav", "embclip")
    prio = [_checkpoint(tmp_path / f"prio{i}.pt", "fleenav", "prioritized", i, model)[0] for i in (2, 0, 1)]
    out = tmp_path / "eval"
    assert (
        main(
            [
                "eval",
                f"checkpoint={ours}",
                f"baselines.embclip={embclip}",
                f"baselines.prioritized=[{','.join(map(str, prio))}]",
                "episodes=1",
                "env.max_steps=6",
                "deterministic=true",
                f"out_dir={out}",
            ]
        )
        == 0
    )
    rows = list(csv.DictReader((out / "table.csv").open()))
    assert [(r["method"], r["prioritized"]) for r in rows] == [
        ("Promptable Behaviors", ""),
        ("Promptable Behaviors", "time_efficiency"),
        ("Promptable Behaviors", "house_exploration"),
        ("Promptable Behaviors", "safety"),
        ("EmbCLIP", ""),
        ("Prioritized EmbCLIP", "time_efficiency"),
        ("Prioritized EmbCLIP", "house_exploration"),
        ("Prioritized EmbCLIP", "safety"),
    ]
    assert rows[1]["reward_weights"] == "0.6 0.2 0.2"  # ν = 3 (FleeNav default)
    assert rows[4]["reward_weights"] == "0.3333 0.3333 0.3333" and rows[7]["reward_weights"] == "0.2 0.2 0.6"
    assert "PLOPL" in (out / "table.md").read_text()
    printed = capsys.readouterr().out
    result = json.loads(printed[printed.index("{\n") :])
    assert set(result["promptability"]) == {"Promptable Behaviors", "Prioritized EmbCLIP"}
    assert result["checkpoints"][0]["sha256"] and len(result["checkpoints"][2]["checkpoints"]) == 3
