"""Where a training run reports: a JSONL file in the run dir, wandb (offline by default), a tqdm bar.

Resuming (``start_frames`` > 0) continues from the checkpoint, which may be older than the last rows
logged (a run killed between two checkpoints): ``metrics.jsonl`` is first cut to the rows at or
before the checkpoint's frame count (a half-written last line goes too), so no frame appears twice.
The wandb run id is kept in the run dir (``wandb_id.txt``) with the last step it was given
(``wandb_step.txt``), so a resumed run appends to the same wandb run; when that run already holds
steps past the checkpoint, wandb would drop (or mis-order) the repeated steps, so the resumed run
goes to a new wandb run instead (same name, ``resumed_from`` in its config) and every wandb run's
steps stay increasing. Rows are logged against a ``frames`` step metric (``define_metric``), not
wandb's own ``step``: wandb drops a row whose ``step`` is not above the last one it saw, which a
resumed run's first rows can be; its own step just counts rows.
"""

from __future__ import annotations

import json
import os
import tempfile
import time
import uuid
from pathlib import Path

from tqdm.auto import tqdm


class RunLogger:
    def __init__(
        self,
        run_dir: Path,
        config: dict,
        *,
        total_frames: int,
        start_frames: int,
        enabled: bool = True,
        use_wandb: bool = True,
        wandb_project: str = "pbrl",
        jsonl: bool = True,
        progress: bool = True,
    ):
        self.enabled = enabled
        self.run_dir = Path(run_dir)
        self._jsonl = None
        if enabled and jsonl:
            truncate_metrics(self.run_dir / "metrics.jsonl", start_frames)
            self._jsonl = open(self.run_dir / "metrics.jsonl", "a")
        self._wandb = None
        self._step_file = self.run_dir / "wandb_step.txt"
        if enabled and use_wandb:
            import wandb

            os.environ.setdefault("WANDB_MODE", "offline")
            os.environ.setdefault("WANDB_SILENT", "true")
            id_file = self.run_dir / "wandb_id.txt"
            run_id = id_file.read_text().strip() if id_file.exists() else None
            config = dict(config)
            if run_id and _read_int(self._step_file) > start_frames:  # the wandb run went past the checkpoint
                config["resumed_from"] = {"wandb_id": run_id, "frames": int(start_frames)}
                run_id = None
            if run_id is None:
                run_id = uuid.uuid4().hex[:12]
                _write_text(self._step_file, str(int(start_frames)))
            _write_text(id_file, run_id)
            self._wandb = wandb.init(
                project=wandb_project,
                id=run_id,
                resume="allow",
                dir=str(self.run_dir),
                config=config,
                name=config.get("name"),
                reinit="finish_previous",
            )
            self._wandb.define_metric("frames")
            self._wandb.define_metric("*", step_metric="frames")
        self._bar = (
            tqdm(
                total=total_frames,
                initial=start_frames,
                unit="frame",
                unit_scale=True,
                dynamic_ncols=True,
                desc=config.get("name", "train"),
            )
            if (enabled and progress)
            else None
        )
        self._t0 = time.time()

    def log(self, frames: int, metrics: dict, new_frames: int = 0) -> None:
        if not self.enabled:
            return
        row = {"frames": frames, "time": round(time.time() - self._t0, 3), **metrics}
        if self._jsonl is not None:
            self._jsonl.write(json.dumps(row) + "\n")
            self._jsonl.flush()
        if self._wandb is not None:
            self._wandb.log({"frames": int(frames), **metrics})
            _write_text(self._step_file, str(int(frames)))
        if self._bar is not None:
            self._bar.update(new_frames)
            shown = {
                k.split("/")[-1]: f"{v:.3g}"
                for k, v in metrics.items()
                if k in ("perf/fps", "train/success", "train/return", "loss/objective")
            }
            self._bar.set_postfix(shown, refresh=False)

    def message(self, text: str) -> None:
        """One line to the terminal, above the progress bar (the JSONL keeps metrics only)."""
        if not self.enabled:
            return
        (self._bar.write if self._bar is not None else print)(text)

    def close(self) -> None:
        if self._bar is not None:
            self._bar.close()
        if self._jsonl is not None:
            self._jsonl.close()
        if self._wandb is not None:
            self._wandb.finish()
            self._wandb = None


def truncate_metrics(path: Path, frames: int) -> int:
    """Keep the rows of the JSONL file ``path`` with ``frames`` at most ``frames`` (and whole JSON lines
    only); rewrite it atomically when anything goes. Returns how many rows were dropped."""
    path = Path(path)
    if not path.exists():
        return 0
    kept, dropped = [], 0
    with open(path) as f:
        for line in f:
            try:
                row = json.loads(line)
                keep = line.endswith("\n") and int(row["frames"]) <= int(frames)
            except (ValueError, KeyError, TypeError):
                keep = False
            if keep:
                kept.append(line)
            else:
                dropped += 1
    if dropped:
        _write_text(path, "".join(kept))
    return dropped


def _read_int(path: Path) -> int:
    try:
        return int(Path(path).read_text().strip())
    except (OSError, ValueError):
        return 0


def _write_text(path: Path, text: str) -> None:
    """Write ``text`` to ``path`` through a unique temporary file and a rename (a kill leaves old or new)."""
    fd, tmp = tempfile.mkstemp(dir=Path(path).parent, prefix=f".{Path(path).name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "w") as f:
            f.write(text)
        os.chmod(tmp, 0o644)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
