"""A file cut off mid-write reads up to its last complete chunk, with a warning naming file and offset."""

import re
import warnings

import pytest
import torch
from mcap.reader import make_reader

from pbrl.data import EpisodeDataset, EpisodeRecorder, TruncatedFileWarning
from tests.data.episodes import OBJECTNAV, synthetic_episode


@pytest.fixture(scope="module")
def recorded(tmp_path_factory):
    """4 episodes in small chunks (several per episode), and the file's own index of chunks / episode records."""
    path = tmp_path_factory.mktemp("trunc") / "full.mcap"
    eps = [synthetic_episode(12 + 3 * i, seed=i, resolution=24) for i in range(4)]
    with EpisodeRecorder(path, task="objectnav", objectives=OBJECTNAV, image_format="png", chunk_size=3000) as rec:
        for e in eps:
            rec.write_episode(e)
    with open(path, "rb") as f:
        summary = make_reader(f).get_summary()
    chunks = sorted((c.chunk_start_offset, c.chunk_start_offset + c.chunk_length) for c in summary.chunk_indexes)
    records = [m.offset + m.length for m in summary.metadata_indexes if m.name == "pbrl.episode"]
    # the chunk holding an episode's end is the last one before its summary record
    last_chunk_end = [
        max(end for start, end in chunks if start < m.offset)
        for m in summary.metadata_indexes
        if m.name == "pbrl.episode"
    ]
    assert len(chunks) > 2 * len(eps)
    return path, eps, chunks, records, last_chunk_end


def _read(path, summaries=False):
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        ds = EpisodeDataset(path)
        got = list(ds.summaries() if summaries else ds)
    return got, [w for w in caught if issubclass(w.category, TruncatedFileWarning)]


def test_complete_file_reads_without_warning(recorded):
    path, eps, *_ = recorded
    got, warned = _read(path)
    assert len(got) == len(eps) and not warned


def test_cut_files_read_to_their_last_whole_chunk(recorded, tmp_path):
    path, eps, chunks, records, last_chunk_end = recorded
    data = path.read_bytes()
    cuts = sorted(
        {
            9,
            100,
            *(len(data) * i // 7 for i in range(1, 7)),
            chunks[3][1],
            chunks[3][1] + 5,
            (chunks[5][0] + chunks[5][1]) // 2,
            records[1] - 1,
            records[1],
            len(data) - 30,
            len(data) - 1,
        }
    )
    for cut in cuts:
        cut_path = tmp_path / f"cut_{cut}.mcap"
        cut_path.write_bytes(data[:cut])
        got, warned = _read(cut_path)
        expect = sum(end <= cut for end in last_chunk_end)
        assert len(got) == expect, cut
        for g, e in zip(got, eps):
            assert torch.equal(g["rgb"], e["rgb"]) and torch.equal(g["next", "sub_rewards"], e["next", "sub_rewards"])
        assert len(warned) == 1, cut
        msg = str(warned[0].message)
        assert str(cut_path) in msg and f"{expect} complete episode" in msg
        offset = int(re.search(r"after byte (\d+) of (\d+)", msg).group(1))
        whole = max([end for _, end in chunks if end <= cut], default=8)
        assert whole <= offset <= cut, (cut, offset, whole)
        done_until = last_chunk_end[expect - 1] if expect else 0
        partial = [c for c in chunks if c[0] >= done_until and c[1] <= cut]  # whole chunks of the next episode
        if expect < len(eps) and partial:
            assert f"dropped the incomplete episode {expect}" in msg
        summaries, warned = _read(cut_path, summaries=True)
        assert len(summaries) == sum(end <= cut for end in records) and len(warned) == 1
        for s, e in zip(summaries, eps):
            assert torch.equal(s["sub_rewards"], e["next", "sub_rewards"].double().sum(0))


def test_writer_killed_before_close_leaves_every_finished_episode(tmp_path):
    path = tmp_path / "live.mcap"
    rec = EpisodeRecorder(path, task="objectnav", objectives=OBJECTNAV)
    for i in range(3):
        rec.write_episode(synthetic_episode(5, seed=i))
    snapshot = tmp_path / "killed.mcap"
    snapshot.write_bytes(path.read_bytes())  # what is on disk if the process dies now
    rec.close()
    got, warned = _read(snapshot)
    assert len(got) == 3 and len(warned) == 1 and "3 complete episode" in str(warned[0].message)


def _same(a, b):
    assert set(a.keys(True, True)) == set(b.keys(True, True))
    for k in a.keys(True, True):
        assert torch.equal(a[k], b[k]), k

    def info(td):
        return {k: v for k, v in td.get_non_tensor("episode_info").items() if k != "file"}

    assert info(a) == info(b)


def test_one_episode_by_index(recorded, tmp_path):
    """``EpisodeDataset.episode(i)`` gives what iteration gives, through the index of a complete file
    (several chunks per episode) and by streaming a cut-off one; an episode it lacks is a KeyError."""
    path, *_, last_chunk_end = recorded
    whole, _ = _read(path)
    ds = EpisodeDataset(path)
    for i in (3, 0, 2, 1):
        _same(ds.episode(i), whole[i])
    with pytest.raises(KeyError, match="no complete episode 4"):
        ds.episode(4)
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(path.read_bytes()[: last_chunk_end[2] + 10])
    streamed, warned = _read(cut)
    assert warned and len(streamed) == 3  # episode 2's last chunk is whole: it is complete
    ds = EpisodeDataset(cut)
    for i in (2, 0, 1):
        _same(ds.episode(i), whole[i])
    with pytest.raises(KeyError, match="no complete episode 3"):
        ds.episode(3)
