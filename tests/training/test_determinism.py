"""Same seed, same config, same result on CPU: two grid-backend trainings give bit-identical models."""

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
    return load_checkpoint(run_dir / "checkpoints" / "last.pt")["model"]


def test_same_seed_same_checkpoint(tmp_path):
    a = _train(tmp_path / "a", "seed=3")
    b = _train(tmp_path / "b", "seed=3")
    c = _train(tmp_path / "c", "seed=4")
    assert a.keys() == b.keys()
    for k in a:
        assert torch.equal(a[k], b[k]), f"{k} differs between two runs with the same seed"
    assert any(not torch.equal(a[k], c[k]) for k in a), "another seed gave the same model"
