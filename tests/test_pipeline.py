"""`pbrl demo pipeline=smoke`: the README's main command end to end on the smoke settings."""

import json

import pytest

from pbrl.cli import main as pbrl


def test_pipeline_smoke_end_to_end(tmp_path, capsys):
    out = tmp_path / "demo"
    assert pbrl(["demo", "pipeline=smoke", f"out_dir={out}"]) == 0
    printed = capsys.readouterr().out
    summary = json.loads((out / "summary.json").read_text())

    # 1. training checkpoint, 2. the K+1 table (6 rows for ObjectNav), 3. MCAP, 4-5. weights
    assert (out / "train" / "checkpoints" / "last.pt").is_file()
    table = (out / "eval" / "table.md").read_text()
    assert table.count("| Promptable Behaviors |") == 6 and "Promptability" in table
    from pbrl.data import EpisodeDataset

    # 2b. the SAPIEN transfer replays the grid table's episodes: the same house, goal and start pose
    grid, sapien = (
        [json.loads(x) for x in (out / d / "episodes.jsonl").read_text().splitlines()] for d in ("eval", "eval_sapien")
    )
    assert len(grid) == 12 and len(sapien) == 6  # 2 grid episodes per row, the transfer replays the first
    first = [g for g in grid if g["index"] == 0]
    assert all(
        (g["house"], g["goal"], g["start"]) == (s["house"], s["goal"], s["start"]) for g, s in zip(first, sapien)
    )
    # ... and the same action noise: the summary counts the episodes that came out step for step the same
    same = sum(
        g["steps"] == s["steps"] and g["sub_rewards"] == pytest.approx(s["sub_rewards"], abs=1e-4)
        for g, s in zip(first, sapien)
    )
    assert summary["transfer"]["same_episodes"] == {"same": same, "of": 6}
    # the transfer's promptability is set beside the grid table's on the same (first) episodes
    from types import SimpleNamespace

    from pbrl.evaluation.table import promptability, row_from_episodes

    rows = [row_from_episodes("Promptable Behaviors", g["prioritized"], [SimpleNamespace(**g)]) for g in first]
    a, b = promptability(rows, [r.prioritized for r in rows[1:]])["Promptable Behaviors"]
    assert summary["transfer"]["grid_promptability_same_episodes"] == {"Promptable Behaviors": f"{a}/{b}"}
    # ... and each row's lead in the transfer against its lead in the grid on those episodes (one each)
    gaps = summary["transfer"]["lead_gaps"]["Promptable Behaviors"]
    assert set(gaps) == {r.prioritized for r in rows[1:]}
    by_row = {g["prioritized"]: g for g in first}
    sap = {s["prioritized"]: s for s in sapien}
    for k, v in gaps.items():
        rival = v["rival"]
        assert v["reference"] == pytest.approx(by_row[k]["sub_rewards"][k] - by_row[rival]["sub_rewards"][k])
        assert v["other"] == pytest.approx(sap[k]["sub_rewards"][k] - sap[rival]["sub_rewards"][k])
        assert v["gap"] == pytest.approx(v["other"] - v["reference"]) and v["se"] == 0.0
    episodes = list(EpisodeDataset(out / "record" / "episodes.mcap", task="objectnav", num_objectives=5))
    assert len(episodes) == 2
    for method in ("group", "language"):
        w = json.loads((out / "infer" / f"{method}.json").read_text())["w"]
        assert len(w) == 5 and sum(w) == pytest.approx(1.0) and min(w) >= 0
    # the 'urgent' scenario's instruction puts time efficiency first
    lang = summary["inferred"]["language"]["w"]
    assert max(range(5), key=lambda i: lang[i]) == 0
    assert (
        "=== pbrl demo: done ===" in printed and "cosine similarity" in printed and str(out / "summary.json") in printed
    )
    # the wall seconds of every stage line, and their total
    sec = summary["seconds"]
    assert {"train", "eval", "transfer", "record", "infer group", "infer language", "total"} <= set(sec)
    assert all(v >= 0 for v in sec.values()) and sec["total"] == pytest.approx(
        sum(sec.values()) - sec["total"], abs=0.5
    )
    assert "wall time:" in printed


def test_pipeline_smoke_fleenav(tmp_path):
    """``pbrl demo task=fleenav`` as the README writes it: the task group, K = 3, no instruction to infer from;
    with ``cpu_quick_fleenav``'s per-objective critic and normalised advantage columns, so a policy without
    fixed units, whose group stage then compares the env's sums (``comparisons.units=auto``, the default;
    policy units are refused there)."""
    import json

    out = tmp_path / "demo"
    as_cpu_quick = "train.overrides=['model.critic=per_objective','algo.objective_advantage_norm=true']"
    assert pbrl(["demo", "task=fleenav", "pipeline=smoke", as_cpu_quick, f"out_dir={out}"]) == 0
    summary = json.loads((out / "summary.json").read_text())
    assert len(summary["expert_weights"]) == 3 and len(summary["inferred"]["group"]["w"]) == 3
    assert "language" not in summary["inferred"]  # FleeNav scenarios have weights, not instructions
    assert summary["transfer"]["promptability"]  # the grid-trained policy was also evaluated in SAPIEN
    units = json.loads((out / "infer" / "group.json").read_text())["metadata"]["units"]
    assert units["mode"].startswith("raw (auto") and set(units["multipliers"].values()) == {1.0}


DISTILL = (  # Hydra's override grammar: values holding "=" are quoted
    "+train.distill.objectnav={frames:64,fine_tune:['algo.rollout_length=8'],"
    "specialists:{object_exploration:['algo.lr=0.002'],safety:['collector.total_frames=128']},"
    "then:{safety:['algo.lr=0.004']},base_teaches:[house_exploration],student:['algo.lr=0.003']}"
)


def test_pipeline_distillation_stages_fine_tune_a_specialist_then_the_student(tmp_path, capsys):
    """``train.distill.<task>``: the trained policy, copies fine-tuned at the object and safety rows' prompts
    (the safety one for its own number of frames, then fine-tuned once more from itself: ``then``, in the
    same lane), then the student fine-tuned from the first with the object copy, the safety copy's second
    fine-tune and the first run as teachers; every later stage uses the student."""
    from pbrl.training.checkpoint import load_checkpoint

    out = tmp_path / "demo"
    assert pbrl(["demo", "pipeline=smoke", f"out_dir={out}", DISTILL, "train.parallel=2"]) == 0
    summary = json.loads((out / "summary.json").read_text())
    base, spec, safe, again, student = (
        out / d / "checkpoints" / "last.pt"
        for d in ("train", "train_object_exploration", "train_safety", "train_safety_then", "train_student")
    )
    assert summary["outputs"]["checkpoint"] == str(student)
    s = load_checkpoint(spec)
    assert s["config"]["init_from"] == str(base) and s["counters"]["frames"] == 64
    assert s["config"]["env"]["reward_weights"] == {
        **s["config"]["env"]["reward_weights"],
        "mode": "fixed",
        "weights": [0.125, 0.125, 0.125, 0.5, 0.125],  # the K+1 table's object row (nu = 4)
    }
    assert s["config"]["algo"]["lr"] == 0.002
    assert load_checkpoint(safe)["counters"]["frames"] == 128  # its own overrides come after the plan's frames
    a = load_checkpoint(again)  # from the safety copy, with its overrides (its w, its frames) and then its own
    assert a["config"]["init_from"] == str(safe) and a["counters"]["frames"] == 128
    assert a["config"]["env"]["reward_weights"]["weights"] == [0.125, 0.125, 0.125, 0.125, 0.5]
    assert a["config"]["algo"]["lr"] == 0.004
    t = load_checkpoint(student)["config"]
    assert t["init_from"] == str(base) and t["env"]["reward_weights"]["mode"] == "dirichlet"
    assert t["algo"]["teachers"] == {
        "object_exploration": str(spec),
        "safety": str(again),
        "house_exploration": str(base),
    }
    assert t["algo"]["lr"] == 0.003 and t["algo"]["rollout_length"] == 8
    assert t["algo"]["teacher_base"] == str(base)  # what algo.teacher_guide moves the targets away from
    printed = capsys.readouterr().out
    assert "[1/6] train (specialists): 3 runs, 2 at a time" in printed  # side by side (train.parallel)
    assert "  specialist object_exploration: 64 frames" in printed and "  specialist safety: 128 frames" in printed
    assert f"  specialist safety (then): 128 frames, from {safe}" in printed
    assert "[1/6] train (student)" in printed
    assert "train (specialists)" in summary["seconds"]


def _tiny_run(run_dir, *overrides):
    from pbrl.commands import train as train_command

    return train_command.compose(
        [
            "experiment=smoke_grid",
            "task=objectnav",
            "collector.total_frames=128",
            "logging.progress=false",
            "torch_threads=1",  # as the demo's runs name theirs: a spawned process's default is every core
            "update_threads=2",
            *overrides,
        ],
        run_dir,
    )


def test_runs_side_by_side_give_the_checkpoints_of_runs_one_after_another(tmp_path):
    """``train.parallel``: runs trained in spawned lane processes, side by side (three runs on two lanes:
    one lane trains two, one after the other), end with the bytes that the same runs trained in this
    process one after another end with; a run that fails is named with its log's last line, after the
    others have finished and kept their checkpoints, and its lane goes on with the next run."""
    import torch

    from pbrl.commands import train as train_command

    seeds = (0, 1, 2)
    for seed in seeds:
        train_command.run(_tiny_run(tmp_path / f"alone{seed}", f"seed={seed}"))
    train_command.run_side_by_side(
        [(f"run {seed}", _tiny_run(tmp_path / f"side{seed}", f"seed={seed}")) for seed in seeds], parallel=2
    )
    for seed in seeds:
        a, b = (
            torch.load(tmp_path / f"{d}{seed}" / "checkpoints" / "last.pt", weights_only=True)["model"]
            for d in ("alone", "side")
        )
        assert a.keys() == b.keys() and all(torch.equal(a[k], b[k]) for k in a)
        assert "pbrl train: 128 frames" in (tmp_path / f"side{seed}" / "train.log").read_text()
    (tmp_path / "bad.pt").write_bytes(b"not a checkpoint")
    with pytest.raises(RuntimeError, match=r"train \(broken\) failed: .*bad\.pt") as err:
        train_command.run_side_by_side(
            [
                [  # a chain: the run after the broken one starts from it, so it is not run
                    ("broken", _tiny_run(tmp_path / "broken", f"init_from={tmp_path / 'bad.pt'}")),
                    ("after", _tiny_run(tmp_path / "after", f"init_from={tmp_path / 'broken' / 'last.pt'}")),
                ],
                ("fine", _tiny_run(tmp_path / "fine", "seed=2")),
            ],
            parallel=1,  # one lane: the fine run comes after the broken chain, in the same process
        )
    assert "fine" not in str(err.value)
    assert "train (after) failed: not run: it starts from broken, which failed" in str(err.value)
    assert not (tmp_path / "after").exists()
    assert (tmp_path / "fine" / "checkpoints" / "last.pt").is_file()
    with pytest.raises(ValueError, match="train.parallel must be an integer >= 1 or auto, got 0"):
        train_command.parallel_runs(0)


def test_a_lane_that_dies_is_reported_with_the_runs_it_left(tmp_path):
    """A lane process killed in the middle of its first run (as the OOM killer would): both of its runs
    are named as failed, with the lane's exit code, and nothing hangs."""
    import multiprocessing as mp
    import os
    import signal
    import threading

    from pbrl.commands import train as train_command

    def kill_the_lane():
        while not (tmp_path / "long" / "metrics.jsonl").exists():  # it is training
            threading.Event().wait(0.1)
        for child in mp.active_children():
            os.kill(child.pid, signal.SIGKILL)

    killer = threading.Thread(target=kill_the_lane, daemon=True)
    killer.start()
    runs = [
        ("long", _tiny_run(tmp_path / "long", "collector.total_frames=100000000")),
        ("next", _tiny_run(tmp_path / "next", "seed=1")),
    ]
    with pytest.raises(RuntimeError) as err:
        train_command.run_side_by_side(runs, parallel=1)
    message = str(err.value)
    assert "train (long) failed: its process ended (exit codes -9)" in message
    assert "train (next) failed: its process ended (exit codes -9)" in message
    killer.join(timeout=5)


@pytest.mark.parametrize(
    "override, message",
    [
        ("+train.distill.objectnav={frames:64,specialists:{objects:[]}}", "'objects' is not an objective of objectnav"),
        ("+train.distill.objectnav={frames:64,teachers:[]}", "train.distill.objectnav: unknown entries ['teachers']"),
        (
            "+train.distill.objectnav={frames:64,then:{safety:[]}}",
            "train.distill.objectnav.then: 'safety' is not one of the specialists ([])",
        ),
        ("+train.distill.objectnav={frames:64,student:['algo.lr_typo=1']}", "lr_typo"),
        ("+train.distill.objectnav={frames:64,student:['algo.lr=-1']}", "algo.lr must be > 0, got -1"),
        (
            "+train.distill.objectnav={frames:64,specialists:{safety:['collector.stop_when={metric:houses,at_least:1}']}}",
            "collector.stop_when.metric: 'houses' is not a logged episode metric",
        ),
        ("infer.overrides=['comparisons.typo=1']", "Key 'typo' is not in struct"),  # a later stage's, at once
        ("eval.overrides=['sweep.pointz=6']", "Key 'pointz' is not in struct"),
    ],
)
def test_pipeline_distillation_plan_is_checked_before_anything_runs(tmp_path, capsys, monkeypatch, override, message):
    from pbrl.cli import command_line

    monkeypatch.delenv("PBRL_DEBUG", raising=False)
    out = tmp_path / "demo"
    assert command_line(["demo", "pipeline=smoke", f"out_dir={out}", override]) == 2
    err = capsys.readouterr().err
    assert message in err and err.startswith("pbrl demo:") and len(err.strip().splitlines()) == 1
    assert not (out / "train").exists()


def test_the_default_pipeline_composes_its_runs_and_stops_the_house_specialist_on_touring(tmp_path):
    """The shipped ``pipeline=full``: the first run, four specialists and the student compose and pass the
    train checks; the house specialist is capped at 100k frames and stops once its training episodes
    tour 2.6 house exploration on average (docs/training.md, session 26)."""
    from pbrl.commands.demo import _compose, train_runs

    c = _compose("demo", [f"out_dir={tmp_path}"])
    runs = {name: cfg for name, _, cfg in train_runs(c, "objectnav", 0, tmp_path)}
    assert list(runs) == [
        "train",
        "specialist object_exploration",
        "specialist house_exploration",
        "specialist time_efficiency",
        "specialist safety",
        "student",
    ]
    house = runs["specialist house_exploration"]
    assert house["collector"]["total_frames"] == 100000
    assert house["collector"]["stop_when"] == {"metric": "sub_return/house_exploration", "at_least": 2.6}
    assert house["env"]["reward_weights"]["weights"] == [0.125, 0.125, 0.5, 0.125, 0.125]
    assert all(runs[n]["collector"]["stop_when"] is None for n in runs if n != "specialist house_exploration")
    assert set(runs["student"]["algo"]["teachers"]) == {
        "object_exploration",
        "house_exploration",
        "time_efficiency",
        "safety",
    }
    top = "+train.distill.objectnav.then={safety:['env.reward_weights.weights=[0.025,0.025,0.025,0.025,0.9]']}"
    c = _compose("demo", [f"out_dir={tmp_path}", top])  # session 35's probe: the safety copy again at the top
    runs = {name: cfg for name, _, cfg in train_runs(c, "objectnav", 0, tmp_path)}
    then = runs["specialist safety (then)"]
    assert then["init_from"] == str(tmp_path / "train_safety" / "checkpoints" / "last.pt")
    assert then["env"]["reward_weights"]["weights"] == [0.025, 0.025, 0.025, 0.025, 0.9]
    assert then["collector"]["total_frames"] == 200000 and then["algo"]["objective_scales"]["safety"] == 9.0
    assert runs["student"]["algo"]["teachers"]["safety"] == str(
        tmp_path / "train_safety_then" / "checkpoints" / "last.pt"
    )
