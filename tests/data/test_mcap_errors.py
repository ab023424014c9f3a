"""Bad input gets a clear error: files that are not MCAP, not pbrl datasets, of another K / task; bad episodes."""

import pytest
import torch
from mcap.writer import Writer

from pbrl.data import DatasetFormatError, DatasetMismatchError, EpisodeDataset, EpisodeRecorder, read_dataset_info
from tests.data.episodes import FLEENAV, OBJECTNAV, synthetic_episode


def _fleenav_file(path):
    with EpisodeRecorder(path, task="fleenav", objectives=FLEENAV) as rec:
        rec.write_episode(synthetic_episode(4, k=3))
    return path


@pytest.mark.parametrize("content", [b"", b"hello, this is text\n", b"\x89PNG\r\n\x1a\n" + bytes(64)])
def test_not_mcap_is_a_clear_error(tmp_path, content):
    path = tmp_path / "x.mcap"
    path.write_bytes(content)
    with pytest.raises(DatasetFormatError, match="is not an MCAP file"):
        list(EpisodeDataset(path))
    with pytest.raises(DatasetFormatError, match="is not an MCAP file"):
        list(EpisodeDataset(path).summaries())


def test_foreign_mcap_is_a_clear_error(tmp_path):
    path = tmp_path / "other.mcap"
    with open(path, "wb") as f:
        w = Writer(f)
        w.start()
        sid = w.register_schema("x", "jsonschema", b"{}")
        cid = w.register_channel("/chatter", "json", sid)
        w.add_message(cid, 1, b"{}", 1)
        w.finish()
    for read in (list, lambda ds: list(ds.summaries())):
        with pytest.raises(DatasetFormatError, match="not a pbrl episode dataset"):
            read(EpisodeDataset(path))


def test_other_k_or_task_is_a_clear_error(tmp_path):
    path = _fleenav_file(tmp_path / "flee.mcap")
    assert read_dataset_info(path).num_objectives == 3
    with pytest.raises(DatasetMismatchError, match=r"K = 3 .* but K = 5 was requested"):
        list(EpisodeDataset(path, num_objectives=5))
    with pytest.raises(DatasetMismatchError, match="task = 'fleenav'"):
        list(EpisodeDataset(path, task="objectnav").summaries())
    with pytest.raises(DatasetMismatchError, match="objectives"):
        list(EpisodeDataset(path, objectives=["time_efficiency", "safety", "house_exploration"]))
    assert len(list(EpisodeDataset(path, task="fleenav", num_objectives=3))) == 1


def test_files_of_different_k_do_not_mix(tmp_path):
    with EpisodeRecorder(tmp_path / "a.mcap", task="objectnav", objectives=OBJECTNAV) as rec:
        rec.write_episode(synthetic_episode(3))
    _fleenav_file(tmp_path / "b.mcap")
    it = iter(EpisodeDataset(tmp_path))
    assert len(next(it)) == 3
    with pytest.raises(DatasetMismatchError, match="b.mcap records task = 'fleenav'"):
        next(it)


def test_missing_paths(tmp_path):
    with pytest.raises(FileNotFoundError, match="no such file"):
        EpisodeDataset(tmp_path / "nope.mcap")
    with pytest.raises(FileNotFoundError, match="no \\*.mcap files"):
        EpisodeDataset(tmp_path)


def test_bad_episodes_are_refused_and_earlier_ones_kept(tmp_path):
    path = tmp_path / "e.mcap"
    rec = EpisodeRecorder(path, task="objectnav", objectives=OBJECTNAV)
    rec.write_episode(synthetic_episode(3))
    with pytest.raises(ValueError, match="3 sub-rewards per step but this file records K=5"):
        rec.write_episode(synthetic_episode(3, k=3))
    with pytest.raises(ValueError, match="batch size \\[2, 3\\]"):
        rec.write_episode(torch.stack([synthetic_episode(3), synthetic_episode(3, seed=1)]))
    with pytest.raises(ValueError, match="lacks \\['pose'\\]"):
        rec.write_episode(synthetic_episode(3).exclude("pose"))
    rec.close()
    assert len(list(EpisodeDataset(path))) == 1
    with pytest.raises(ValueError, match="image_format"):
        EpisodeRecorder(tmp_path / "f.mcap", task="objectnav", objectives=OBJECTNAV, image_format="bmp")
    with pytest.raises(ValueError, match="compression"):
        EpisodeRecorder(tmp_path / "f.mcap", task="objectnav", objectives=OBJECTNAV, compression="gzip")
