"""Fuzz tests (hypothesis) of the parsers that read untrusted input: the house JSON loader, the MCAP
episode reader (bytes flipped, cut, crafted chunk sizes and metadata) and the LLM-answer parser.
Over 1,000 cases each, nothing but the documented error types may come out."""

import io
import json
import struct
import warnings

import numpy as np
import pytest

hypothesis = pytest.importorskip("hypothesis")
from hypothesis import HealthCheck, given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402

from pbrl.data import DatasetFormatError, DatasetMismatchError, EpisodeDataset, EpisodeRecorder  # noqa: E402
from pbrl.data import mcap_layout as L  # noqa: E402
from pbrl.envs.houses import generate_house  # noqa: E402
from pbrl.envs.houses.house import House  # noqa: E402
from tests.data.episodes import OBJECTNAV, synthetic_episode  # noqa: E402

CASES = settings(max_examples=1000, deadline=None, suppress_health_check=list(HealthCheck), derandomize=True)
JSON = st.recursive(
    st.none() | st.booleans() | st.integers(-(2**70), 2**70) | st.floats(allow_nan=True) | st.text(max_size=8),
    lambda inner: st.lists(inner, max_size=4) | st.dictionaries(st.text(max_size=6), inner, max_size=4),
    max_leaves=12,
)
HOUSE = generate_house(3, "small").to_dict()


def _paths(d, prefix=()):
    """Every (path, value) inside a JSON-like value."""
    yield prefix, d
    if isinstance(d, dict):
        for k, v in d.items():
            yield from _paths(v, (*prefix, k))
    elif isinstance(d, list):
        for i, v in enumerate(d):
            yield from _paths(v, (*prefix, i))


HOUSE_PATHS = [p for p, _ in _paths(HOUSE) if p]


@CASES
@given(st.lists(st.tuples(st.sampled_from(HOUSE_PATHS), JSON | st.just("<delete>")), min_size=1, max_size=3))
def test_house_json_loader(edits):
    d = json.loads(json.dumps(HOUSE))
    for path, value in edits:
        node = d
        try:
            for key in path[:-1]:
                node = node[key]
            if value == "<delete>":
                del node[path[-1]]
            else:
                node[path[-1]] = value
        except (KeyError, IndexError, TypeError):
            continue  # an earlier edit removed or replaced the parent
    try:
        house = House.from_dict(d)
    except ValueError:
        return
    assert house.width > 0 and np.isfinite(house.width)
    for o in house.objects:
        assert len(o.position) == 3 and all(np.isfinite(o.position))


@CASES
@given(JSON)
def test_house_json_loader_on_any_json(value):
    try:
        House.from_dict(value)
    except ValueError:
        pass


def _dataset_bytes() -> bytes:
    buf = io.BytesIO()
    with EpisodeRecorder(buf, task="objectnav", objectives=OBJECTNAV, image_format="png", chunk_size=2048) as rec:
        for seed in range(2):
            rec.write_episode(synthetic_episode(3, seed=seed, resolution=4))
    return buf.getvalue()


try:
    GOOD = _dataset_bytes()
except TypeError:  # a recorder that takes only paths
    GOOD = None


@pytest.fixture(scope="module")
def good(tmp_path_factory):
    global GOOD
    if GOOD is None:
        path = tmp_path_factory.mktemp("mcap") / "good.mcap"
        with EpisodeRecorder(path, task="objectnav", objectives=OBJECTNAV, image_format="png", chunk_size=2048) as rec:
            for seed in range(2):
                rec.write_episode(synthetic_episode(3, seed=seed, resolution=4))
        GOOD = path.read_bytes()
    return GOOD


def _read_all(path) -> None:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        try:
            for _ in EpisodeDataset(path, decode_images=True):
                pass
        except (DatasetFormatError, DatasetMismatchError):
            pass
        try:
            for _ in EpisodeDataset(path).summaries(with_info=True):
                pass
        except (DatasetFormatError, DatasetMismatchError):
            pass


def test_mcap_reader_on_flipped_and_cut_bytes(good, tmp_path):
    @CASES
    @given(
        st.lists(st.tuples(st.integers(0, len(good) - 1), st.integers(0, 255)), max_size=6), st.integers(8, len(good))
    )
    def run(flips, cut):
        data = bytearray(good[:cut])
        for pos, byte in flips:
            if pos < len(data):
                data[pos] = byte
        path = tmp_path / "f.mcap"
        path.write_bytes(bytes(data))
        _read_all(path)

    run()


def _chunk_offsets(data: bytes) -> list[int]:
    """Byte offsets of the chunk records (opcode 0x06) at the top level of an MCAP file."""
    out, pos = [], 8
    while pos + 9 <= len(data):
        op, length = data[pos], struct.unpack_from("<Q", data, pos + 1)[0]
        if op == 0x06:
            out.append(pos)
        if op == 0x0F:  # footer
            break
        pos += 9 + length
    return out


def test_mcap_reader_on_crafted_chunk_sizes(good, tmp_path):
    chunks = _chunk_offsets(good)
    assert chunks, "the test file has chunks"

    @CASES
    @given(
        st.sampled_from(chunks),
        st.sampled_from([0, 8, 16, 24]),
        st.integers(0, 2**64 - 1) | st.sampled_from([0, 1, 2**31, 2**63, 2**64 - 1]),
    )
    def run(chunk, field, value):
        data = bytearray(good)
        # chunk record: opcode, length, then message_start_time, message_end_time, uncompressed_size, crc...
        offset = chunk + 1 if field == 0 else chunk + 9 + field - 8
        struct.pack_into("<Q", data, offset, value)
        path = tmp_path / "c.mcap"
        path.write_bytes(bytes(data))
        _read_all(path)

    run()


def test_mcap_reader_on_crafted_metadata(tmp_path):
    from mcap.writer import Writer

    fields = st.dictionaries(
        st.sampled_from(["format", "format_version", "task", "objectives", "actions", "x"]),
        st.sampled_from(
            [L.FORMAT, "1", "99", "-1", "objectnav", "[]", "[1, 2]", '{"a": 1}', json.dumps(OBJECTNAV), "nope", ""]
        ),
        max_size=6,
    )
    episode = st.dictionaries(
        st.sampled_from(["summary", "metadata"]),
        st.sampled_from(
            ["{}", "[]", "1", "null", '{"episode": 0}', "{bad", json.dumps({"sub_rewards": {}, "episode": "x"})]
        ),
        max_size=2,
    )

    @CASES
    @given(fields, st.lists(episode, max_size=2), st.booleans())
    def run(info, episodes, valid_format):
        if valid_format:
            info = {**info, "format": L.FORMAT}
        path = tmp_path / "m.mcap"
        with open(path, "wb") as f:
            w = Writer(f)
            w.start()
            w.add_metadata(L.DATASET_RECORD, info)
            for e in episodes:
                w.add_metadata(L.EPISODE_RECORD, e)
            w.finish()
        _read_all(path)

    run()


@CASES
@given(
    st.text(max_size=200)
    | st.lists(
        st.sampled_from(
            [
                "Answer:",
                "[",
                "]",
                ",",
                " ",
                "0.2",
                "1e308",
                "-1",
                "nan",
                "inf",
                "weights",
                "\n",
                "0",
                "1",
                ":",
                "=",
                "3",
            ]
        ),
        max_size=30,
    ).map("".join),
    st.integers(1, 6),
)
def test_llm_answer_parser(text, k):
    from pbrl.preferences.language_prompts import AnswerParseError, parse_weight_answer

    try:
        w = parse_weight_answer(text, k)
    except AnswerParseError:
        return
    w = np.asarray(w, dtype=np.float64)
    assert w.shape == (k,) and np.all(np.isfinite(w))
