"""Same seed, same config, same result on CPU: two grid-backend trainings give bit-identical checkpoints
(model, optimiser, counters and the RNG states it stores; only the run dir in the config differs)."""

import torch

from pbrl.cli import main as pbrl
from pbrl.training.checkpoint import load_checkpoint


def _train(run_dir, *overrides):
    pbrl(
        [
            "train",
            "experiment=smoke_grid",
            f"hydra.run.dir={run_dir}",
            "logging.progress=false",
            "logging.wandb=false",
            "collector.total_frames=512",
            *overrides,
        ]
    )
    return load_checkpoint(run_dir / "checkpoints" / "last.pt")


def _equal(x, y) -> bool:
    if isinstance(x, torch.Tensor):
        return isinstance(y, torch.Tensor) and torch.equal(x, y)
    if isinstance(x, dict):
        return isinstance(y, dict) and x.keys() == y.keys() and all(_equal(x[k], y[k]) for k in x)
    if isinstance(x, (list, tuple)):
        return len(x) == len(y) and all(_equal(i, j) for i, j in zip(x, y))
    return x == y


def test_same_seed_same_checkpoint(tmp_path):
    import numpy as np

    np.random.seed(123)  # whatever the process's global RNGs hold before, the checkpoint must not show it
    a = _train(tmp_path / "a", "seed=3")
    np.random.rand(7)
    b = _train(tmp_path / "b", "seed=3")
    c = _train(tmp_path / "c", "seed=4")
    for k in a["model"]:
        assert torch.equal(a["model"][k], b["model"][k]), f"{k} differs between two runs with the same seed"
    for part in ("optimizer", "counters", "rng"):
        assert _equal(a[part], b[part]), f"the checkpoints' {part} differ between two runs with the same seed"
    assert any(not torch.equal(a["model"][k], c["model"][k]) for k in a["model"]), "another seed gave the same model"


def test_update_threads_same_seed_same_checkpoint(tmp_path):
    """``update_threads=2`` (the PPO update on two threads, collection on one) is reproducible too, and
    leaves the process's thread count as it found it."""
    before = torch.get_num_threads()
    a = _train(tmp_path / "a", "seed=3", "torch_threads=1", "update_threads=2")
    assert torch.get_num_threads() == 1
    b = _train(tmp_path / "b", "seed=3", "torch_threads=1", "update_threads=2")
    torch.set_num_threads(before)
    for part in ("model", "optimizer", "counters"):
        assert _equal(a[part], b[part]), f"the checkpoints' {part} differ between two update_threads=2 runs"
