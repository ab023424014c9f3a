"""Write → read round trips: real env rollouts and synthetic episodes come back with equal values."""

import math

import pytest
import torch

from pbrl.data import EpisodeDataset, EpisodeRecorder
from tests.data.episodes import OBJECTNAV, synthetic_episode

ROLLOUT_KEYS = [
    "pose",
    "reward_weights",
    "action",
    "goal",
    "done",
    "terminated",
    "truncated",
    ("next", "pose"),
    ("next", "reward_weights"),
    ("next", "sub_rewards"),
    ("next", "task_reward"),
    ("next", "reward"),
    ("next", "done"),
    ("next", "terminated"),
    ("next", "truncated"),
    ("next", "goal"),
]


def _write(path, episodes, **kw):
    with EpisodeRecorder(path, task="objectnav", objectives=OBJECTNAV, **kw) as rec:
        for td, house, meta in episodes:
            rec.write_episode(td, house=house, metadata=meta)
    return path


def test_real_rollouts_round_trip_exactly_with_png(tmp_path, rollouts):
    categories = rollouts[0][2]
    path = tmp_path / "real.mcap"
    with EpisodeRecorder(
        path, task="objectnav", objectives=OBJECTNAV, target_categories=categories, image_format="png"
    ) as rec:
        for i, (td, house, _) in enumerate(rollouts):
            assert rec.write_episode(td, house=house, metadata={"policy": "untrained", "seed": 3, "i": i}) == i
    back = list(EpisodeDataset(path, task="objectnav", num_objectives=5))
    assert len(back) == len(rollouts)
    for (td, house, _), got in zip(rollouts, back):
        assert got.batch_size == td.batch_size
        for key in ROLLOUT_KEYS:
            assert torch.equal(got.get(key), td.get(key).to(got.get(key).dtype)), key
        assert torch.equal(got["rgb"], td["rgb"]) and torch.equal(got["next", "rgb"], td["next", "rgb"])
        assert torch.allclose(got["logits"], torch.log_softmax(td["logits"], -1), atol=1e-6)
        assert torch.allclose(got["action_log_prob"], td["action_log_prob"], atol=1e-6)
        for metric in ("success", "spl", "distance_to_goal", "episode_length", "collisions"):
            assert got["next", metric][-1].item() == pytest.approx(td["next", metric][-1].item())
        info = got.get_non_tensor("episode_info")
        assert info["house"]["seed"] == house.seed and info["house"]["preset"] == house.preset == "small"
        assert info["target"] == categories[int(td["goal"][0])]
        assert info["metadata"]["policy"] == "untrained" and info["task"] == "objectnav"
    summaries = list(EpisodeDataset(path).summaries())
    for (td, _, _), s in zip(rollouts, summaries):
        assert torch.equal(s["sub_rewards"], td["next", "sub_rewards"].double().sum(0))
        assert torch.equal(s["reward_weights"], td["reward_weights"][0])
        assert s["length"].item() == len(td)
        assert s["task_return"].item() == pytest.approx(td["next", "task_reward"].double().sum().item())
        assert s["terminated"].item() == bool(td["next", "terminated"][-1])
        assert s["metrics", "spl"].item() == pytest.approx(td["next", "spl"][-1].item())


def test_jpeg_frames_are_close_and_png_exact(tmp_path):
    ep = synthetic_episode(6, smooth=True, resolution=32)
    for fmt, tol in (("jpeg", 4.0), ("png", 0.0)):
        path = _write(tmp_path / f"{fmt}.mcap", [(ep, None, {})], image_format=fmt)
        (got,) = EpisodeDataset(path)
        err = (got["rgb"].float() - ep["rgb"].float()).abs()
        assert err.mean() <= tol and (fmt == "jpeg" or err.max() == 0), (fmt, err.mean())
        assert torch.equal(got["action"], ep["action"]) and torch.equal(got["pose"], ep["pose"])


def test_step_by_step_recording_equals_whole_episode(tmp_path, rollouts):
    td, house, _ = rollouts[1]
    a, b = tmp_path / "whole.mcap", tmp_path / "steps.mcap"
    _write(a, [(td, house, {"k": 1})], start_time_ns=0)
    with EpisodeRecorder(b, task="objectnav", objectives=OBJECTNAV, start_time_ns=0) as rec:
        rec.begin_episode(house=house, metadata={"k": 1})
        for t in range(len(td)):
            rec.add_step(td[t])
        assert rec.end_episode() == 0
    (x,), (y,) = EpisodeDataset(a), EpisodeDataset(b)
    assert (x.exclude("episode_info") == y.exclude("episode_info")).all()


def test_weights_changing_mid_episode_and_impossible_actions(tmp_path):
    ep = synthetic_episode(8, weight_change_at=3, seed=2)
    ep["logits"][2, 4] = -math.inf  # an action the policy never takes: log π = -inf (null in JSON)
    (got,) = EpisodeDataset(_write(tmp_path / "w.mcap", [(ep, None, {})]))
    assert torch.equal(got["reward_weights"], ep["reward_weights"])
    assert torch.equal(got["next", "reward_weights"], ep["next", "reward_weights"])
    assert got["logits"][2, 4].item() == -math.inf
    assert torch.allclose(got["logits"][2, :4], torch.log_softmax(ep["logits"][2], -1)[:4])


def test_many_files_and_directories_are_read_lazily_in_order(tmp_path):
    eps = [synthetic_episode(3 + i, seed=i) for i in range(5)]
    _write(tmp_path / "a.mcap", [(e, None, {"i": i}) for i, e in enumerate(eps[:3])])
    _write(tmp_path / "b.mcap", [(e, None, {"i": i + 3}) for i, e in enumerate(eps[3:])])
    got = list(EpisodeDataset(tmp_path))
    assert [g.get_non_tensor("episode_info")["metadata"]["i"] for g in got] == [0, 1, 2, 3, 4]
    assert all(torch.equal(g["next", "sub_rewards"], e["next", "sub_rewards"]) for g, e in zip(got, eps))
    table = EpisodeDataset([tmp_path / "a.mcap", tmp_path / "b.mcap"]).summary_table()
    assert table.batch_size == (5,) and table["file_index"].tolist() == [0, 0, 0, 1, 1]
    assert torch.allclose(table["sub_rewards"], torch.stack([e["next", "sub_rewards"].double().sum(0) for e in eps]))
    # lazy: the first episode comes before the second file is even opened
    (tmp_path / "c.mcap").write_bytes(b"not yet written")
    it = iter(EpisodeDataset([tmp_path / "a.mcap", tmp_path / "c.mcap"]))
    assert len(next(it)) == 3
    assert sum(1 for _ in zip(range(2), it)) == 2


def test_images_can_be_skipped(tmp_path):
    ep = synthetic_episode(4)
    (got,) = EpisodeDataset(_write(tmp_path / "x.mcap", [(ep, None, {})]), decode_images=False)
    assert "rgb" not in got.keys() and torch.equal(got["pose"], ep["pose"])


def _identity(x):
    return x


def test_dataloader_workers_split_the_files(tmp_path):
    from torch.utils.data import DataLoader

    for name, seed in (("a", 0), ("b", 1), ("c", 2)):
        _write(tmp_path / f"{name}.mcap", [(synthetic_episode(3, seed=seed), None, {"file": name})])
    loader = DataLoader(
        EpisodeDataset(tmp_path), batch_size=None, num_workers=2, collate_fn=_identity, multiprocessing_context="fork"
    )
    got = sorted(ep.get_non_tensor("episode_info")["metadata"]["file"] for ep in loader)
    assert got == ["a", "b", "c"]
