"""Where a training run reports: a JSONL file in the run dir, wandb (offline by default), a tqdm bar.

The wandb run id is kept in the run dir, so a resumed run appends to the same wandb run.
"""

from __future__ import annotations

import json
import os
import time
import uuid
from pathlib import Path

from tqdm.auto import tqdm


class RunLogger:
    def __init__(self, run_dir: Path, config: dict, *, total_frames: int, start_frames: int, enabled: bool = True,
                 use_wandb: bool = True, wandb_project: str = "pbrl", jsonl: bool = True, progress: bool = True):
        self.enabled = enabled
        self.run_dir = Path(run_dir)
        self._jsonl = open(self.run_dir / "metrics.jsonl", "a") if (enabled and jsonl) else None
        self._wandb = None
        if enabled and use_wandb:
            import wandb

            os.environ.setdefault("WANDB_MODE", "offline")
            os.environ.setdefault("WANDB_SILENT", "true")
            id_file = self.run_dir / "wandb_id.txt"
            run_id = id_file.read_text().strip() if id_file.exists() else uuid.uuid4().hex[:12]
            id_file.write_text(run_id)
            self._wandb = wandb.init(project=wandb_project, id=run_id, resume="allow", dir=str(self.run_dir),
                                     config=config, name=config.get("name"), reinit="finish_previous")
        self._bar = (tqdm(total=total_frames, initial=start_frames, unit="frame", unit_scale=True,
                          dynamic_ncols=True, desc=config.get("name", "train"))
                     if (enabled and progress) else None)
        self._t0 = time.time()

    def log(self, frames: int, metrics: dict, new_frames: int = 0) -> None:
        if not self.enabled:
            return
        row = {"frames": frames, "time": round(time.time() - self._t0, 3), **metrics}
        if self._jsonl is not None:
            self._jsonl.write(json.dumps(row) + "\n")
            self._jsonl.flush()
        if self._wandb is not None:
            self._wandb.log(metrics, step=frames)
        if self._bar is not None:
            self._bar.update(new_frames)
            shown = {k.split("/")[-1]: f"{v:.3g}" for k, v in metrics.items()
                     if k in ("perf/fps", "train/success", "train/return", "loss/objective")}
            self._bar.set_postfix(shown, refresh=False)

    def close(self) -> None:
        if self._bar is not None:
            self._bar.close()
        if self._jsonl is not None:
            self._jsonl.close()
        if self._wandb is not None:
            self._wandb.finish()
            self._wandb = None
