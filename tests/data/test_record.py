"""``pbrl record``: episodes of a scripted policy / a checkpoint on fixed seeds, read back from the file."""

import json
import math

import pytest
import torch

from pbrl.cli import main
from pbrl.data import EpisodeDataset, read_dataset_info
from pbrl.modules.simplex import sample_dirichlet

SMALL = ["env.house.preset=small", "env.resolution=32", "env.max_steps=12"]


def test_record_scripted_policy(tmp_path, capsys):
    out = tmp_path / "scripted.mcap"
    assert main(["record", "policy=scripted", "episodes=2", "random_prob=0.2", f"out={out}", *SMALL]) == 0
    result = json.loads(capsys.readouterr().out)
    assert result["out"] == str(out) and result["episodes"] == 2
    info = read_dataset_info(out)
    assert info.task == "objectnav" and info.num_objectives == 5 and info.extra["policy"] == "scripted"
    episodes = list(EpisodeDataset(out, task="objectnav"))
    assert len(episodes) == 2
    draws = torch.tensor(sample_dirichlet(5, 2, rng=0), dtype=torch.float32)
    p = 0.2
    allowed = torch.tensor([math.log(1 - p + p / 3), math.log(p / 3), math.log(1 - p)])
    for i, ep in enumerate(episodes):
        meta = ep.get_non_tensor("episode_info")
        assert meta["metadata"]["seed"] == i and meta["house"]["preset"] == "small" and meta["target"]
        assert torch.allclose(ep["reward_weights"], draws[i].expand_as(ep["reward_weights"]))
        assert len(ep) <= 12 and bool(ep["next", "done"][-1])
        # the scripted agent's exact action distribution: a mixture of its greedy action and U{0, 1, 2}
        assert torch.allclose(ep["logits"].exp().sum(-1), torch.ones(len(ep)))
        assert torch.equal(ep["action_log_prob"], ep["logits"].gather(1, ep["action"][:, None])[:, 0])
        assert all(torch.isclose(allowed, v).any() for v in ep["action_log_prob"])
    with pytest.raises(FileExistsError, match="overwrite=true"):
        main(["record", "policy=scripted", "episodes=1", f"out={out}", *SMALL])


def test_record_config_errors(tmp_path):
    with pytest.raises(ValueError, match="needs checkpoint=PATH"):
        main(["record", f"out={tmp_path / 'a.mcap'}"])
    with pytest.raises(ValueError, match="unknown policy"):
        main(["record", "policy=greedy", f"out={tmp_path / 'a.mcap'}"])
    with pytest.raises(ValueError, match="must sum to 1"):
        main(
            [
                "record",
                "policy=random",
                "reward_weights.mode=fixed",
                "reward_weights.weights=[0.5,0.5,0.5,0,0]",
                f"out={tmp_path / 'a.mcap'}",
                *SMALL,
            ]
        )
    assert not (tmp_path / "a.mcap").exists()


@pytest.mark.slow
def test_record_from_checkpoint(tmp_path, capsys):
    from pbrl.training.checkpoint import file_sha256, save_checkpoint
    from pbrl.training.env_factory import build_actor_critic

    cfg = {"env": {"task": "fleenav", "resolution": 32, "max_steps": 12, "house": {"preset": "small"}}, "model": {}}
    model, _ = build_actor_critic(cfg)
    ckpt = save_checkpoint(tmp_path / "last.pt", model=model, optimizer=None, counters={"frames": 640}, config=cfg)
    out = tmp_path / "ckpt.mcap"
    w = "[0.6,0.2,0.2]"
    assert (
        main(
            [
                "record",
                f"checkpoint={ckpt}",
                "episodes=1",
                "reward_weights.mode=fixed",
                f"reward_weights.weights={w}",
                f"out={out}",
                "env.house.preset=small",
                "env.max_steps=12",
            ]
        )
        == 0
    )
    info = read_dataset_info(out)
    assert info.task == "fleenav" and info.objectives == ["time_efficiency", "house_exploration", "safety"]
    assert json.loads(info.extra["checkpoint"]) == {"path": str(ckpt), "sha256": file_sha256(ckpt), "step": 640}
    (ep,) = EpisodeDataset(out, task="fleenav", num_objectives=3)
    assert ep.get_non_tensor("episode_info")["metadata"]["checkpoint"]["sha256"] == file_sha256(ckpt)
    assert torch.allclose(ep["reward_weights"], torch.tensor([0.6, 0.2, 0.2]).expand(len(ep), 3))
    assert torch.allclose(ep["logits"].exp().sum(-1), torch.ones(len(ep)), atol=1e-5)
    assert "goal" not in ep.keys()
