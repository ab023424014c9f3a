"""The command line as a user meets it: every user error is one line ``pbrl <cmd>: ...`` on stderr
with exit code 2, before any work is done (no env built, no file or folder written);
``PBRL_DEBUG=1`` shows the traceback. And ``pbrl train task=mo_gym env_id=...`` as the README writes it."""

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from pbrl.cli import check_number, check_writable, command_line, train_overrides


def _pbrl(cwd: Path, *args: str, debug: bool = False, timeout: int = 300) -> subprocess.CompletedProcess:
    env = {**os.environ, "PBRL_DEBUG": "1" if debug else ""}
    return subprocess.run(
        [sys.executable, "-m", "pbrl.cli", *args], cwd=cwd, env=env, capture_output=True, text=True, timeout=timeout
    )


def _one_line(r: subprocess.CompletedProcess, cmd: str) -> str:
    assert r.returncode == 2, (r.returncode, r.stderr[-2000:])
    lines = [ln for ln in r.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1 and lines[0].startswith(f"pbrl {cmd}: "), r.stderr[-2000:]
    return lines[0]


PROBES = [
    (("eval", "policy=random", "episodes=-1"), "episodes must be >= 1"),
    (("eval", "checkpoint=missing.pt"), "does not exist"),
    (("eval", "checkpoint=corrupt.pt"), "not a readable checkpoint"),
    (("eval", "policy=random", "env.house.preset=nope"), "unknown house preset 'nope'"),
    (("eval", "episodes=5", "bogus_key=1"), "bogus_key"),
    (("record", "policy=random", "episodes=abc"), "episodes must be an integer, got 'abc'"),
    (("record", "policy=random", "out=blocker/x.mcap"), "out=blocker/x.mcap"),
    (("record", "checkpoint=corrupt.pt"), "not a readable checkpoint"),
    (("render-house", "house.preset=nope"), "unknown house preset 'nope'"),
    (("render-house", "house.split=val"), "house.seed=3 is not in the procthor 'val' split"),
    (("render-house", "max_steps=0"), "max_steps must be >= 1"),
    (("serve", "host=0.0.0.0"), "allow_remote=true"),
    (("serve", "checkpoint=missing.pt"), "does not exist"),
    (("infer", "method=group", "comparisons.pool_size=64"), "give scenario=<urgent|"),  # before the pool's rollouts
    (("train", "env.house.rooms=3"), "Key 'rooms' not in 'HouseConfig'"),
    (("train", "algo.minibatches=3"), "algo.minibatches=3 must divide"),
    (("train", "experiment=nope"), "experiment/nope"),
    (("train", "resume=true", "hydra.run.dir=trained", "task=fleenav"), "trained on task 'objectnav'"),
]


@pytest.fixture(scope="module")
def workdir(tmp_path_factory):
    d = tmp_path_factory.mktemp("errors")
    (d / "corrupt.pt").write_bytes(os.urandom(512))
    (d / "blocker").write_text("a file where a folder should be")
    # a finished objectnav checkpoint, for the task-mismatch probe
    import torch

    from pbrl.training.checkpoint import save_checkpoint

    save_checkpoint(
        d / "trained" / "checkpoints" / "last.pt",
        model=torch.nn.Linear(1, 1),
        optimizer=None,
        counters={"frames": 1, "updates": 1, "episodes": 0},
        config={"env": {"task": "objectnav"}},
        extra={"objectives": []},
    )
    return d


@pytest.mark.parametrize("args,message", PROBES, ids=[" ".join(a) for a, _ in PROBES])
def test_user_error_is_one_line_and_nothing_is_written(workdir, args, message, monkeypatch, capsys):
    monkeypatch.chdir(workdir)
    monkeypatch.delenv("PBRL_DEBUG", raising=False)
    before = sorted(p.relative_to(workdir) for p in workdir.rglob("*"))
    assert command_line(list(args)) == 2
    lines = [ln for ln in capsys.readouterr().err.splitlines() if ln.strip()]
    assert len(lines) == 1 and lines[0].startswith(f"pbrl {args[0]}: "), lines
    assert message in lines[0], lines[0]
    new = {p.relative_to(workdir) for p in workdir.rglob("*")} - set(before)
    if args[0] == "train":  # Hydra makes its run dir (.hydra/, train.log) before the job starts; nothing else
        new = {p for p in new if not (".hydra" in p.parts or p.name == "train.log" or (workdir / p).is_dir())}
    assert not new, new  # no outputs, no checkpoint, no metrics


def test_the_installed_command_and_debug(workdir):
    line = _one_line(_pbrl(workdir, "render-house", "house.preset=nope"), "render-house")
    assert "unknown house preset" in line
    r = _pbrl(workdir, "render-house", "house.preset=nope", debug=True)
    assert r.returncode != 0 and "Traceback" in r.stderr and "unknown house preset" in r.stderr


def test_helpers_name_the_key(tmp_path):
    assert check_number({"a": {"b": 3}}, "a.b", int, 1) == 3
    for value, why in (("x", "an integer"), (2.5, "an integer"), (True, "an integer"), (0, ">= 1")):
        with pytest.raises(ValueError, match=f"a.b must be {why}"):
            check_number({"a": {"b": value}}, "a.b", int, 1)
    with pytest.raises(ValueError, match="must be a number"):
        check_number({"x": float("nan")}, "x", float)
    assert check_writable(tmp_path / "new" / "deeper" / "f.mcap", "out") == tmp_path / "new" / "deeper" / "f.mcap"
    assert not (tmp_path / "new").exists()  # checking creates nothing
    (tmp_path / "file").write_text("")
    with pytest.raises(NotADirectoryError, match="not a folder"):
        check_writable(tmp_path / "file" / "x.mcap", "out")
    with pytest.raises(IsADirectoryError, match="is a folder"):
        check_writable(tmp_path, "out")


def test_task_picks_its_model_unless_the_command_line_does():
    assert train_overrides(["task=mo_gym", "env_id=x"]) == ["model=state_mlp", "task=mo_gym", "env_id=x"]
    assert train_overrides(["task=mo_gym", "model=small_cnn"]) == ["task=mo_gym", "model=small_cnn"]
    assert train_overrides(["task=mo_gym", "experiment=smoke"]) == ["task=mo_gym", "experiment=smoke"]
    assert train_overrides(["task=objectnav"]) == ["task=objectnav"]


def test_mo_gym_task_trains_as_the_readme_writes_it(tmp_path):
    pytest.importorskip("mo_gymnasium")
    r = _pbrl(
        tmp_path,
        "train",
        "task=mo_gym",
        "env_id=deep-sea-treasure-v0",
        f"hydra.run.dir={tmp_path / 'run'}",
        "collector.total_frames=64",
        "logging.progress=false",
        "logging.wandb=false",
        timeout=600,
    )
    assert r.returncode == 0, r.stderr[-3000:]
    summary = json.loads((tmp_path / "run" / "summary.json").read_text())
    assert summary["frames"] >= 64 and len(summary["objectives"]) == 2  # deep-sea-treasure: K = 2


def test_a_missing_extra_is_one_line_naming_it(monkeypatch, capsys):
    """``pbrl serve`` without the serve extra installed: one line saying which extra brings the module."""
    for name in [m for m in sys.modules if m == "pbrl.serve" or m.startswith("pbrl.serve.")]:
        monkeypatch.delitem(sys.modules, name)
    monkeypatch.setitem(sys.modules, "fastapi", None)  # `import fastapi` now raises ModuleNotFoundError
    assert command_line(["serve"]) == 2
    lines = [ln for ln in capsys.readouterr().err.splitlines() if ln.strip()]
    assert lines == ["pbrl serve: fastapi is not installed; it comes with pip install 'pbrl[serve]'"]
