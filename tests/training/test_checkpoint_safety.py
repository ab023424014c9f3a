"""Checkpoints are data: a pickle that would run code is refused before any of it runs, RNG states
round-trip through ``weights_only=True`` loading, and format-1 checkpoints (numpy RNG arrays) still load."""

import os
import random
import threading
from pathlib import Path

import numpy as np
import pytest
import torch

from pbrl.training import checkpoint as ck
from pbrl.training.checkpoint import (
    CheckpointError,
    load_checkpoint,
    load_policy,
    rng_state,
    save_checkpoint,
    set_rng_state,
)


class _Payload:
    """Unpickling this calls ``exec``: it writes ``marker`` (what an attacker's checkpoint would do)."""

    def __init__(self, marker: Path):
        self.marker = str(marker)

    def __reduce__(self):
        return (exec, (f"open({self.marker!r}, 'w').write('pwned')",))


def _evil_checkpoint(path: Path, marker: Path) -> Path:
    torch.save(
        {
            "format": ck.FORMAT,
            "version": ck.VERSION,
            "model": {},
            "architecture": {},
            "optimizer": None,
            "counters": {"frames": 0},
            "rng": None,
            "config": {"env": {"task": "objectnav"}},
            "extra": {"payload": _Payload(marker)},
        },
        path,
    )
    return path


def test_malicious_pickle_is_refused_and_does_not_run(tmp_path):
    marker = tmp_path / "pwned.txt"
    evil = _evil_checkpoint(tmp_path / "evil.pt", marker)
    # the file really is malicious: an unsafe load would run it
    torch.load(evil, weights_only=False)
    assert marker.read_text() == "pwned"
    marker.unlink()
    for load in (load_checkpoint, load_policy):
        with pytest.raises(CheckpointError, match="refused.*could run code"):
            load(evil)
        assert not marker.exists()


@pytest.mark.parametrize("cmd", [["eval", "episodes=1"], ["record", "episodes=1"], ["serve"]])
def test_commands_refuse_a_malicious_checkpoint_in_one_line(tmp_path, cmd, monkeypatch, capsys):
    from pbrl.cli import command_line

    monkeypatch.chdir(tmp_path)
    monkeypatch.delenv("PBRL_DEBUG", raising=False)
    marker = tmp_path / "pwned.txt"
    evil = _evil_checkpoint(tmp_path / "evil.pt", marker)
    extra = {
        "record": [f"out={tmp_path / 'x.mcap'}"],
        "eval": [f"out_dir={tmp_path / 'eval'}"],
        "serve": [f"data_dir={tmp_path / 'serve'}"],
    }[cmd[0]]
    assert command_line([*cmd, f"checkpoint={evil}", *extra]) == 2
    lines = capsys.readouterr().err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith(f"pbrl {cmd[0]}: ") and "could run code" in lines[0], lines
    assert not marker.exists()


def test_rng_state_is_plain_data_and_restores_every_generator(tmp_path):
    torch.manual_seed(1), np.random.seed(2), random.seed(3)
    np.random.standard_normal()  # leaves a cached gaussian in numpy's state
    state = rng_state()
    want = (torch.rand(3), np.random.standard_normal(3), [random.random() for _ in range(3)])
    path = tmp_path / "c.pt"
    torch.save({"rng": state}, path)
    loaded = torch.load(path, weights_only=True)["rng"]  # no allowlist needed: tensors and ints only
    torch.manual_seed(9), np.random.seed(9), random.seed(9)
    set_rng_state(loaded)
    got = (torch.rand(3), np.random.standard_normal(3), [random.random() for _ in range(3)])
    assert torch.equal(want[0], got[0]) and np.array_equal(want[1], got[1]) and want[2] == got[2]


def test_format_1_checkpoint_with_numpy_rng_still_loads(tmp_path):
    model = torch.nn.Linear(2, 1)
    np.random.seed(5)
    old_rng = {"torch": torch.get_rng_state(), "numpy": np.random.get_state(), "python": random.getstate()}
    expected = np.random.random(2)
    path = tmp_path / "old.pt"
    torch.save(
        {
            "format": ck.FORMAT,
            "version": 1,
            "model": model.state_dict(),
            "architecture": ck.architecture(model),
            "optimizer": None,
            "counters": {"frames": 3},
            "rng": old_rng,
            "config": {},
            "extra": {},
        },
        path,
    )
    state = load_checkpoint(path)
    assert state["version"] == 1 and state["counters"]["frames"] == 3
    np.random.seed(0)
    set_rng_state(state["rng"])
    assert np.array_equal(np.random.random(2), expected)


def test_newer_format_and_garbage_are_refused(tmp_path):
    newer = tmp_path / "newer.pt"
    torch.save({"format": ck.FORMAT, "version": ck.VERSION + 1}, newer)
    with pytest.raises(CheckpointError, match="format 3"):
        load_checkpoint(newer)
    garbage = tmp_path / "garbage.pt"
    garbage.write_bytes(os.urandom(256))
    with pytest.raises(CheckpointError, match="not a readable checkpoint"):
        load_checkpoint(garbage)
    with pytest.raises(FileNotFoundError):
        load_checkpoint(tmp_path / "missing.pt")


def test_concurrent_saves_leave_one_whole_checkpoint(tmp_path):
    path = tmp_path / "ckpt" / "last.pt"
    models = [torch.nn.Linear(64, 64) for _ in range(8)]
    errors = []

    def save(i):
        try:
            save_checkpoint(path, model=models[i], optimizer=None, counters={"frames": i}, config={"i": i})
        except Exception as e:  # noqa: BLE001 - reported below
            errors.append(e)

    threads = [threading.Thread(target=save, args=(i,)) for i in range(8)]
    [t.start() for t in threads]
    [t.join() for t in threads]
    assert not errors
    state = load_checkpoint(path)
    i = state["config"]["i"]
    assert state["counters"]["frames"] == i
    assert torch.equal(state["model"]["weight"], models[i].weight)
    assert [p.name for p in path.parent.iterdir()] == ["last.pt"]  # no temporary file left behind
