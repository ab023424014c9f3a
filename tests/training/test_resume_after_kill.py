"""Training killed with SIGKILL between two checkpoints, then resumed: ``metrics.jsonl`` holds every
frame count once, in order, and every wandb run's logged steps increase (read from wandb's own
offline ``.wandb`` files)."""

import json
import os
import signal
import struct
import subprocess
import sys
import time
from collections import defaultdict
from pathlib import Path

import pytest

from pbrl.training.run_logger import truncate_metrics

# checkpoints several updates apart (an update is 32 frames per env), so rows past the last one exist a while
SMOKE = ["experiment=smoke", "logging.progress=false", "checkpoint.every_frames=512"]


def _frames(run: Path) -> list[int]:
    if not (run / "metrics.jsonl").exists():
        return []
    out = []
    for line in (run / "metrics.jsonl").read_text().splitlines():
        try:
            out.append(json.loads(line)["frames"])
        except ValueError:
            pass  # a line being written
    return out


def _wandb_steps(run: Path) -> dict[str, list[int]]:
    """History rows' ``frames`` per wandb run id, files in creation order (wandb's log: 7-byte header, then
    LevelDB-style records in 32 KiB blocks, each a protobuf ``Record``)."""
    from wandb.proto import wandb_internal_pb2 as pb

    steps = defaultdict(list)
    for f in sorted((run / "wandb").glob("offline-run-*/run-*.wandb")):
        data, pos, block, records, buf = f.read_bytes(), 7, 32768, [], b""
        while pos + 7 <= len(data):
            left = block - pos % block
            if left < 7:
                pos += left
                continue
            _, length, kind = struct.unpack("<IHB", data[pos : pos + 7])
            if kind == 0 and length == 0:
                pos += left
                continue
            chunk, pos = data[pos + 7 : pos + 7 + length], pos + 7 + length
            if kind == 1:
                records.append(chunk)
            elif kind == 2:
                buf = chunk
            elif kind in (3, 4):
                buf += chunk
                if kind == 4:
                    records.append(buf)
        for raw in records:
            r = pb.Record()
            try:
                r.ParseFromString(raw)
            except Exception:  # noqa: BLE001 - the record cut off by the kill
                continue
            if r.WhichOneof("record_type") == "history":  # the frames step metric of each row
                frames = [
                    json.loads(i.value_json) for i in r.history.item if (i.key or "/".join(i.nested_key)) == "frames"
                ]
                steps[f.stem.removeprefix("run-")].extend(frames)
    return dict(steps)


def test_truncate_metrics_keeps_whole_rows_up_to_the_checkpoint(tmp_path):
    f = tmp_path / "metrics.jsonl"
    f.write_text("".join(json.dumps({"frames": n, "x": 1}) + "\n" for n in (32, 64, 96, 128)) + '{"frames": 16')
    assert truncate_metrics(f, 64) == 3
    assert [json.loads(line)["frames"] for line in f.read_text().splitlines()] == [32, 64]
    assert truncate_metrics(f, 64) == 0


@pytest.mark.slow
def test_resume_after_sigkill_repeats_no_rows(tmp_path):
    from pbrl.training.checkpoint import load_checkpoint

    run = tmp_path / "run"
    env = {**os.environ, "PBRL_DEBUG": ""}
    proc = subprocess.Popen(
        [sys.executable, "-m", "pbrl.cli", "train", *SMOKE, f"hydra.run.dir={run}", "collector.total_frames=4096"],
        cwd=tmp_path,
        env=env,
        start_new_session=True,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
    )
    ckpt = run / "checkpoints" / "last.pt"
    deadline = time.time() + 400
    try:
        while time.time() < deadline:  # a checkpoint, and rows logged after it
            if ckpt.exists() and max(_frames(run), default=0) > load_checkpoint(ckpt)["counters"]["frames"]:
                break
            assert proc.poll() is None, proc.stderr.read().decode()[-2000:]
            time.sleep(0.2)
        else:
            pytest.fail("training did not get past its first checkpoint in time")
    finally:
        os.killpg(proc.pid, signal.SIGKILL)
        proc.wait(30)
    saved = load_checkpoint(ckpt)["counters"]["frames"]
    before = _frames(run)
    assert max(before) > saved  # rows past the checkpoint exist: the case that used to repeat
    killed_id = (run / "wandb_id.txt").read_text().strip()

    step = before[0]  # frames per update (32 x envs of the preset)
    total = saved + 2 * step
    r = subprocess.run(
        [
            sys.executable,
            "-m",
            "pbrl.cli",
            "train",
            *SMOKE,
            f"hydra.run.dir={run}",
            "resume=true",
            f"collector.total_frames={total}",
        ],
        cwd=tmp_path,
        env=env,
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert r.returncode == 0, r.stderr[-2000:]
    frames = _frames(run)
    assert frames == sorted(set(frames)), frames  # no row twice, in order
    assert frames == list(range(step, total + 1, step))  # and none missing
    steps = _wandb_steps(run)
    resumed_id = (run / "wandb_id.txt").read_text().strip()
    # the killed run had logged past the checkpoint: those steps stay in its own wandb run
    assert resumed_id != killed_id and set(steps) <= {killed_id, resumed_id}
    for run_id, s in steps.items():
        assert s == sorted(set(s)), (run_id, s)
    assert steps[resumed_id] == list(range(saved + step, total + 1, step))
