"""`pbrl train` end to end on the smoke preset: train, checkpoint, resume, reload the policy; bad input."""

import json
import logging
import os
import subprocess
import sys
from pathlib import Path

import pytest
import torch

from pbrl.cli import main as pbrl
from pbrl.evaluation.evaluate import load_checkpoint_policy
from pbrl.training.checkpoint import CheckpointError, load_checkpoint, load_policy, software_differences
from tests.training.smoke import GRID
from tests.training.smoke import train_smoke as _train


def _rows(run_dir: Path) -> list[dict]:
    return [json.loads(line) for line in (run_dir / "metrics.jsonl").read_text().splitlines()]


def test_smoke_train_checkpoint_resume_and_reload(tmp_path, caplog):
    run = tmp_path / "run"
    first = _train(run)
    assert first["frames"] == 256 and first["updates"] == 8
    assert first["software"]["torch"] == torch.__version__  # what the bytes depend on besides seed and config
    recorded = set(first["software"])
    assert {
        "torchrl",
        "tensordict",
        "numpy",
        "python",
        "cpu",
        "cpu_capability",
        "kernel_caps",
        "torch_threads",
    } <= recorded
    state = load_checkpoint(run / "checkpoints" / "last.pt")
    assert state["counters"]["frames"] == 256
    assert state["config"]["env"]["task"] == "objectnav"
    rows = _rows(run)
    assert [r["frames"] for r in rows] == [32 * i for i in range(1, 9)]
    assert {"loss/objective", "loss/critic", "perf/fps", "train/success", "sub_return/safety"} <= set(rows[-1])
    assert (run / "wandb").is_dir()  # offline wandb run beside the JSONL

    # a second run into the same dir without resume=true must not touch the checkpoint
    before = (run / "checkpoints" / "last.pt").read_bytes()
    with pytest.raises(SystemExit, match="resume=true"):
        _train(run)
    assert (run / "checkpoints" / "last.pt").read_bytes() == before

    # resume (with two env worker processes): the step count continues
    second = _train(run, "resume=true", "collector.total_frames=384", "collector.num_workers=2")
    assert second["frames"] == 384 and second["updates"] == 8 + 2
    frames = [r["frames"] for r in _rows(run)]
    assert frames[:8] == [32 * i for i in range(1, 9)] and frames[8:] == [320, 384]
    assert _train(run, "resume=true", "collector.total_frames=384")["already_done"]  # finished: a no-op

    # the saved policy reloads into the same network and runs in its env
    bundle = load_policy(run / "checkpoints")
    assert bundle.task == "objectnav" and bundle.step == 384 and len(bundle.objectives) == 5
    saved = load_checkpoint(run / "checkpoints" / "last.pt")["model"]
    for k, v in bundle.actor_critic.state_dict().items():
        assert torch.equal(v, saved[k]), k
    env = bundle.make_env(reward_weights={"mode": "fixed", "weights": [0.6, 0.1, 0.1, 0.1, 0.1]})
    td = env.rollout(5, bundle.actor_critic.get_policy_operator(), break_when_any_done=False)
    assert td["reward_weights"][0, 0, 0].item() == pytest.approx(0.6)
    env.close()

    # the checkpoint records the software it was trained under; eval names what differs (and still runs)
    assert bundle.software == second["software"] and software_differences(bundle.software) == []
    state = load_checkpoint(run / "checkpoints" / "last.pt")
    state["extra"]["software"] = {**state["extra"]["software"], "numpy": "1.0.0"}
    torch.save(state, tmp_path / "older.pt")
    logger = logging.getLogger("pbrl.evaluation.evaluate")  # "pbrl" does not propagate (pbrl's own handler)
    logger.addHandler(caplog.handler)
    try:
        assert load_checkpoint_policy(str(tmp_path / "older.pt"), "objectnav").software["numpy"] == "1.0.0"
    finally:
        logger.removeHandler(caplog.handler)
    assert f"trained under other software (numpy 1.0.0 -> {second['software']['numpy']})" in caplog.text


def test_software_differences_name_each_changed_entry_but_threads():
    recorded = {"torch": "2.13.0", "numpy": "2.4.6", "cpu": "AMD EPYC", "torch_threads": 1}
    now = {"torch": "2.13.0", "numpy": "2.5.0", "cpu": "Intel Xeon", "torch_threads": 2}
    assert software_differences(recorded, now) == ["cpu AMD EPYC -> Intel Xeon", "numpy 2.4.6 -> 2.5.0"]
    assert software_differences(None, now) == [] and software_differences(recorded, recorded) == []
    # the same CPU model string on another instruction set trains to other bytes: named too
    isa = {"cpu": "AMD EPYC", "cpu_capability": "AVX512"}
    assert software_differences(isa, {**isa, "cpu_capability": "AVX2"}) == ["cpu_capability AVX512 -> AVX2"]
    # a checkpoint from before the capability was recorded has nothing to compare it with
    assert software_differences({"cpu": "AMD EPYC"}, {**isa, "cpu_capability": "AVX2"}) == []


def _fails(capsys, run_dir, *overrides) -> str:
    """Hydra reports a failing job on stderr and exits 1; return what it said."""
    with pytest.raises(SystemExit):
        _train(run_dir, *overrides)
    return capsys.readouterr().err


def test_checkpoint_of_another_architecture_or_task_is_refused(tmp_path, capsys):
    run = tmp_path / "run"
    _train(run, "collector.total_frames=32")
    err = _fails(capsys, run, "resume=true", "collector.total_frames=64", "model.recurrent.hidden_size=16")
    assert (
        "CheckpointError" in err and "is another architecture" in err and "gru.weight_hh_l0 (96, 32) vs (48, 16)" in err
    )
    err = _fails(capsys, run, "resume=true", "collector.total_frames=64", "task=fleenav")
    assert "trained on task 'objectnav', not 'fleenav'" in err
    assert load_checkpoint(run / "checkpoints")["counters"]["frames"] == 32  # nothing lost
    bad = tmp_path / "not_a_checkpoint.pt"
    bad.write_bytes(b"hello")
    with pytest.raises(CheckpointError, match="not a readable checkpoint"):
        load_policy(bad)


# (override, the one-line error it must give); the structured schemas (pbrl/configs/schema.py) check
# names and types of algo and env (env.objectives: the entries of pbrl.configs.objectives.ObjectiveConfig, which
# checks their values), before any env is built
BAD_CONFIGS = [
    ("algo.lrr=1", "Key 'lrr' not in 'PPOConfig'"),
    ("algo.lr=abc", "Value 'abc' of type 'str' could not be converted to Float\n    full_key: algo.lr"),
    ("algo.epochs=1.5", "could not be converted to Integer\n    full_key: algo.epochs"),
    ("env.foo=1", "Key 'foo' not in 'EnvConfig'"),
    ("env.house.bogus=1", "Key 'bogus' not in 'HouseConfig'"),
    ("env.max_steps=soon", "could not be converted to Integer\n    full_key: env.max_steps"),
    ("env.objectives.safety_treshold=3", "Key 'safety_treshold' not in 'ObjectivesConfig'"),
    ("env.objectives.safety_threshold=many", "could not be converted to Integer\n    full_key: env.objectives.safety"),
    ("env.objectives.object_potential=-1", "objectives.object_potential must be >= 0"),
    ("env.objectives.safety_potential=-1", "objectives.safety_potential must be a finite number >= 0"),
    ("env.objectives.object_distance=manhattan", "objectives.object_distance must be 'euclidean' or 'geodesic'"),
    ("algo.minibatches=3", "algo.minibatches=3 must divide the number of envs (1)"),
    ("model.weight_encoder.name=bogus", "unknown weight encoder 'bogus'"),
    ("experiment=nope", "Could not find 'experiment/nope'"),
    ("algo.objective_advantage_norm=true", "algo.objective_advantage_norm needs model.critic=per_objective"),
    ("algo.objective_advantage_gains=[2,1,1,1,1]", "algo.objective_advantage_gains weigh the normalised advantage"),
    ("algo.objective_scales=[1,2]", "algo.objective_scales must be 5 numbers >= 0 (one per objective), got [1, 2]"),
    (
        "algo.objective_scales=[1,1,1,1,-1]",
        "algo.objective_scales must be 5 numbers >= 0 (one per objective), got [1, 1, 1, 1, -1]",
    ),
    ("algo.objective_scales={saftey:2}", "algo.objective_scales names unknown objective(s) ['saftey']"),
    ("algo.objective_scale_schedule=[[0,-1]]", "algo.objective_scale_schedule must be [[frames, factor], ...]"),
    ("algo.entropy_coef_schedule=[[0]]", "algo.entropy_coef_schedule must be [[frames, coef], ...]"),
    ("update_threads=0", "update_threads must be a positive integer or null (= torch_threads), got 0"),
    ("ranks=0", "ranks must be a positive integer (learner processes on this machine), got 0"),
    ("collector.stop_when={metric:train/return}", "collector.stop_when must be null or {metric, at_least}"),
    ("collector.stop_when={metric:train/return,at_least:soon}", "collector.stop_when.at_least must be a finite"),
    (
        "collector.stop_when={metric:sub_return/saftey,at_least:1}",
        "collector.stop_when.metric: 'sub_return/saftey' is not a logged episode metric",
    ),
]


def test_bad_config_is_named(tmp_path, capsys):
    for k, (override, message) in enumerate(BAD_CONFIGS):
        assert message in _fails(capsys, tmp_path / f"run{k}", override), override
        assert not (tmp_path / f"run{k}" / "checkpoints").exists()


def test_stop_when_ends_the_run_at_the_first_full_window_that_reaches_the_threshold(tmp_path):
    """``collector.stop_when`` ends training after the first update whose full episode window has the
    metric's mean >= at_least: the checkpoint and the JSONL end there, a resume is a no-op, and a
    threshold that is never reached trains every frame."""
    stop = "collector.stop_when={metric:train/episode_length,at_least:%s}"
    full = _train(tmp_path / "full", *GRID, "logging.episode_window=6", "collector.total_frames=512")
    rows = _rows(tmp_path / "full")
    assert full["frames"] == 512 and full["stopped_when"] is None
    # the first update at which 6 episodes have ended, and the longest window mean after it
    first = next(i for i, r in enumerate(rows) if r.get("train/episodes", 0) >= 6)
    threshold = max(r["train/episode_length"] for r in rows[first:])
    hit = next(r for r in rows[first:] if r["train/episode_length"] >= threshold)

    run = tmp_path / "stop"
    args = (*GRID, "logging.episode_window=6", "collector.total_frames=512")
    summary = _train(run, *args, stop % threshold)
    assert summary["frames"] == hit["frames"] and summary["stopped"] == 1
    assert summary["stopped_when"]["metric"] == "train/episode_length"
    assert summary["stopped_when"]["value"] == pytest.approx(hit["train/episode_length"])
    kept = [(r["frames"], r.get("train/episodes")) for r in _rows(run)]
    assert kept == [(r["frames"], r.get("train/episodes")) for r in rows if r["frames"] <= hit["frames"]]
    assert load_checkpoint(run / "checkpoints" / "last.pt")["counters"]["frames"] == hit["frames"]
    assert _train(run, *args, stop % threshold, "resume=true")["already_done"]  # stopped: a no-op

    never = _train(tmp_path / "never", *args, stop % 1e9)
    assert never["frames"] == 512 and never["stopped_when"] is None


def test_entropy_coefficient_follows_its_schedule(tmp_path):
    """``algo.entropy_coef_schedule`` sets the coefficient of each update: the logged entropy loss is
    -coef x the logged entropy, 0.4 up to 96 frames and 0 from 160 on (8 updates of 32 frames)."""
    run = tmp_path / "ent"
    _train(run, "algo.entropy_coef_schedule=[[0,0.4],[96,0.4],[128,0.0]]")
    rows = _rows(run)
    early = [r for r in rows if r["frames"] <= 96]
    late = [r for r in rows if r["frames"] >= 160]
    assert len(early) == 3 and len(late) == 4
    for r in early:
        assert r["loss/entropy"] == pytest.approx(-0.4 * r["train/entropy"], rel=1e-4)
    assert all(r["loss/entropy"] == 0 and r["train/entropy"] > 0 for r in late)


def test_per_objective_critic_trains_and_reloads(tmp_path):
    run = tmp_path / "vec"
    _train(run, "model.critic=per_objective", "algo.objective_advantage_norm=true", "collector.total_frames=64")
    bundle = load_policy(run / "checkpoints")
    assert bundle.actor_critic.get_value_head().module.out_features == 6


def test_baselines_fix_weights_and_drop_the_weight_input(tmp_path):
    run = tmp_path / "prio"
    _train(run, "baseline=prioritized", "baseline.objective=2", "collector.total_frames=32")
    cfg = load_checkpoint(run / "checkpoints")["config"]
    assert cfg["env"]["reward_weights"] == {"mode": "fixed", "weights": [1 / 8, 1 / 8, 4 / 8, 1 / 8, 1 / 8]}
    assert cfg["model"]["weight_encoder"] == {"name": "none"}
    bundle = load_policy(run / "checkpoints")
    assert bundle.actor_critic.weight_encoder.module.out_features == 0


def test_mo_gymnasium_task(tmp_path):
    pytest.importorskip("mo_gymnasium")
    summary = _train(tmp_path / "mo", "task=mo_gym", "env_id=deep-sea-treasure-v0", "collector.total_frames=64")
    assert summary["frames"] == 64 and summary["objectives"] == ["objective_0", "objective_1"]


@pytest.mark.slow
def test_torchrun_two_ranks_on_gloo_end_with_identical_parameters(tmp_path):
    """DD-PPO: two CPU processes (gloo), each collecting its own experience; gradients all-reduced."""
    run = tmp_path / "ddp"
    env = {**os.environ, "WANDB_MODE": "offline", "OMP_NUM_THREADS": "1"}
    cmd = [
        sys.executable,
        "-m",
        "torch.distributed.run",
        "--nproc_per_node=2",
        "--master_port=29531",
        "-m",
        "pbrl.cli",
        "train",
        "experiment=smoke",
        f"hydra.run.dir={run}",
        "logging.progress=false",
        "logging.wandb=false",
        "collector.total_frames=128",
    ]
    proc = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr[-3000:]
    summary = json.loads((run / "summary.json").read_text())
    assert summary["world_size"] == 2 and summary["frames"] == 128 and summary["updates"] == 2
    a, b = summary["rank_param_checksums"]
    assert a == b


def test_ranks_two_spawns_dd_ppo_with_identical_parameters(tmp_path):
    """``ranks=2``: ``pbrl train`` launches the two DD-PPO ranks itself (as torchrun would), on the grid
    backend; each collects its own envs' frames, gradients are averaged, parameters stay identical."""
    run = tmp_path / "ranks"
    args = ["experiment=smoke_grid", "ranks=2", "collector.total_frames=512", "logging.wandb=false"]
    pbrl(["train", f"hydra.run.dir={run}", "logging.progress=false", *args])
    summary = json.loads((run / "summary.json").read_text())
    assert summary["world_size"] == 2 and summary["frames"] == 512
    a, b = summary["rank_param_checksums"]
    assert a == b
    load_policy(run / "checkpoints")  # rank 0 saved a whole checkpoint
