"""Training checkpoints: atomic save, resume, and loading a frozen policy for evaluation/inference.

A checkpoint is one ``torch.save`` file holding the model and optimiser states, the step counters,
the RNG states and the resolved training config (from which the policy is rebuilt). Files are
written to a unique temporary name and renamed, so a process killed mid-write leaves the previous
checkpoint intact.

A checkpoint is data, never code: it is read with ``torch.load(weights_only=True)``, which unpickles
only tensors and plain containers (dict, list, tuple, str, numbers, None). That is why the RNG states
are stored as tensors and ints (format 2) instead of numpy/Python objects. Format-1 checkpoints,
whose numpy RNG state is a plain uint32 array, still load: the only extra globals allowed are the
ones that rebuild a numpy array (:data:`NUMPY_ARRAY_GLOBALS`). Anything else that needs a Python
global to unpickle is refused with :class:`CheckpointError` before any of it runs.
"""

from __future__ import annotations

import hashlib
import os
import pickle
import random
import tempfile
import zipfile
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch

from pbrl.configs import merged

FORMAT = "pbrl-checkpoint"
VERSION = 2  # 2: RNG states as tensors/ints (loads with weights_only=True)
LAST = "last.pt"


class CheckpointError(ValueError):
    """A checkpoint that cannot be used here: wrong file, another task, another architecture."""


# ----------------------------------------------------------------------------- RNG
def software_versions() -> dict:
    """What a run's bytes depend on besides seed and config: Python and the numeric packages' versions,
    torch's threads, the CPU and the vector instructions torch dispatches its kernels to
    (``cpu_capability``: e.g. AVX2 or AVX512; two machines that both say "AMD EPYC" can differ here, and
    the same run then trains to other bytes). Same seed and config give the same checkpoint only where
    these match (docs/training.md), so ``summary.json`` records them."""
    import platform
    from importlib import metadata

    out = {"python": platform.python_version(), "machine": platform.machine(), "torch_threads": torch.get_num_threads()}
    for name in ("torch", "torchrl", "tensordict", "numpy", "scipy"):
        try:
            out[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            out[name] = None
    try:
        with open("/proc/cpuinfo") as f:
            out["cpu"] = next((line.split(":", 1)[1].strip() for line in f if line.startswith("model name")), None)
    except OSError:
        out["cpu"] = platform.processor() or None
    out["cpu_capability"] = torch.backends.cpu.get_cpu_capability()
    from pbrl.kernels import kernel_settings

    out["kernel_caps"] = kernel_settings()  # pbrl/kernels.py: the dispatch caps in effect
    return out


def software_differences(recorded: dict | None, current: dict | None = None) -> list[str]:
    """``name recorded -> current`` for each entry of :func:`software_versions` that differs between a
    checkpoint's training run and this process (none when the checkpoint recorded nothing)."""
    if not recorded:
        return []
    current = current if current is not None else software_versions()
    return [
        f"{k} {recorded[k]} -> {current.get(k)}"
        for k in sorted(recorded)
        if k != "torch_threads" and recorded[k] != current.get(k)
    ]


def rng_state() -> dict:
    """The torch, numpy and Python RNG states as tensors and ints (what ``weights_only`` loading accepts)."""
    _, keys, pos, has_gauss, cached = np.random.get_state()
    version, internal, gauss_next = random.getstate()
    return {
        "torch": torch.get_rng_state(),
        "numpy": {
            "keys": torch.from_numpy(keys.astype(np.int64)),
            "pos": int(pos),
            "has_gauss": int(has_gauss),
            "cached_gaussian": float(cached),
        },
        "python": {
            "version": int(version),
            "internal": torch.tensor(internal, dtype=torch.int64),
            "gauss_next": gauss_next,
        },
    }


def seed_rngs(seed: int) -> None:
    """Seed torch's, numpy's and Python's global RNGs. Training draws only from torch's and its own
    generators, but a checkpoint stores all three states: unseeded, numpy's and Python's would come
    from the OS and make the same run's checkpoint bytes differ."""
    torch.manual_seed(seed)
    np.random.seed(seed % 2**32)
    random.seed(seed)


def set_rng_state(state: dict) -> None:
    """Restore :func:`rng_state`'s states (also the format-1 layout: numpy's tuple, Python's tuple)."""
    torch.set_rng_state(state["torch"])
    n, py = state["numpy"], state["python"]
    if isinstance(n, dict):
        keys = np.asarray(n["keys"].numpy() if torch.is_tensor(n["keys"]) else n["keys"], dtype=np.int64)
        np.random.set_state(
            ("MT19937", keys.astype(np.uint32), int(n["pos"]), int(n["has_gauss"]), float(n["cached_gaussian"]))
        )
    else:
        np.random.set_state(tuple(n))
    if isinstance(py, dict):
        internal = py["internal"].tolist() if torch.is_tensor(py["internal"]) else list(py["internal"])
        random.setstate((int(py["version"]), tuple(int(x) for x in internal), py["gauss_next"]))
    else:
        random.setstate((py[0], tuple(py[1]), py[2]))


# ----------------------------------------------------------------------------- save / load
def architecture(model: torch.nn.Module) -> dict[str, tuple[int, ...]]:
    """Parameter/buffer names and shapes: what must match for a state dict to load."""
    return {k: tuple(v.shape) for k, v in model.state_dict().items()}


def save_checkpoint(
    path: str | Path,
    *,
    model: torch.nn.Module,
    optimizer: torch.optim.Optimizer | None,
    counters: dict,
    config: dict,
    extra: dict | None = None,
) -> Path:
    """Write a checkpoint atomically (temporary file + rename) and return its path."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    state = {
        "format": FORMAT,
        "version": VERSION,
        "model": model.state_dict(),
        "architecture": architecture(model),
        "optimizer": optimizer.state_dict() if optimizer is not None else None,
        "counters": dict(counters),
        "rng": rng_state(),
        "config": config,
        "extra": extra or {},
    }
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as f:
            torch.save(state, f)
            f.flush()
            os.fsync(f.fileno())
        os.chmod(tmp, 0o644)  # mkstemp's 0600 would make the checkpoint private to this user
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return path


def _numpy_array_globals() -> list:
    """The globals a pickled plain numpy array needs (format-1 checkpoints' numpy RNG state)."""
    try:
        from numpy._core.multiarray import _reconstruct
    except ImportError:  # numpy < 2
        from numpy.core.multiarray import _reconstruct
    out = [_reconstruct, np.ndarray, np.dtype]
    out += [type(np.dtype(t)) for t in (np.uint32, np.int64, np.float64)]
    return out


NUMPY_ARRAY_GLOBALS = _numpy_array_globals()


def load_checkpoint(path: str | Path, map_location: str | torch.device = "cpu", *, mmap: bool = False) -> dict:
    """Read a checkpoint; a missing file, a file that is not a pbrl checkpoint, or a newer format is an error.

    ``mmap``: map the tensors instead of reading them (a check that needs only the config and counters
    reads a few kB of a large file; the tensors are read if used)."""
    path = Path(path)
    if path.is_dir():
        path = path / LAST
    if not path.is_file():
        raise FileNotFoundError(f"no checkpoint at {path}")
    if not zipfile.is_zipfile(path):  # torch.save writes a zip archive; anything else is not ours
        raise CheckpointError(f"{path} is not a readable checkpoint (not a torch.save archive)")
    try:
        with torch.serialization.safe_globals(NUMPY_ARRAY_GLOBALS):
            state = torch.load(path, map_location=map_location, weights_only=True, mmap=mmap)
    except pickle.UnpicklingError as e:
        globals_ = [line.strip() for line in str(e).splitlines() if "Unsupported global" in line]
        if not globals_:  # not a pickle torch can read at all
            raise CheckpointError(f"{path} is not a readable checkpoint (UnpicklingError)") from None
        # weights_only refused a global: the file wants to call code (or holds objects that are not data)
        raise CheckpointError(
            f"{path} was refused: it is not plain data and loading it could run code "
            f"({globals_[0].split('. ')[0]}); pbrl checkpoints hold only tensors and plain values"
        ) from None
    except Exception as e:  # torch raises several types for a corrupt/foreign file
        raise CheckpointError(
            f"{path} is not a readable checkpoint ({type(e).__name__}: {str(e).splitlines()[0] if str(e) else ''})"
        ) from None
    if not isinstance(state, dict) or state.get("format") != FORMAT:
        raise CheckpointError(f"{path} is not a pbrl checkpoint (no '{FORMAT}' header)")
    if state.get("version", 0) > VERSION:
        raise CheckpointError(f"{path} has checkpoint format {state['version']}; this pbrl reads up to {VERSION}")
    state["path"] = str(path)
    return state


def check_compatible(state: dict, model: torch.nn.Module, *, task: str | None = None) -> None:
    """Raise :class:`CheckpointError` naming what differs when ``state`` cannot load into ``model``."""
    where = state.get("path", "checkpoint")
    saved_task = state.get("config", {}).get("env", {}).get("task")
    if task is not None and saved_task is not None and saved_task != task:
        raise CheckpointError(f"{where} was trained on task {saved_task!r}, not {task!r}")
    want, have = architecture(model), {k: tuple(v) for k, v in state["architecture"].items()}
    missing = sorted(set(want) - set(have))
    unexpected = sorted(set(have) - set(want))
    shapes = sorted(k for k in set(want) & set(have) if want[k] != have[k])
    if missing or unexpected or shapes:
        saved_model = state.get("config", {}).get("model", {})
        parts = []
        if missing:
            parts.append(f"missing {missing[:4]}{' …' if len(missing) > 4 else ''}")
        if unexpected:
            parts.append(f"unexpected {unexpected[:4]}{' …' if len(unexpected) > 4 else ''}")
        if shapes:
            parts.append("shape of " + ", ".join(f"{k} {have[k]} vs {want[k]}" for k in shapes[:4]))
        raise CheckpointError(
            f"{where} is another architecture (saved model config {saved_model}): " + "; ".join(parts)
        )


def file_sha256(path: str | Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


# ----------------------------------------------------------------------------- frozen policies
@dataclass
class PolicyBundle:
    """A trained policy with what is needed to run it: its config, task, objectives and env factory."""

    actor_critic: Any
    config: dict
    task: str
    objectives: list[str]
    step: int
    sha256: str
    path: str
    software: dict | None = None  # software_versions() of the training run (None: a checkpoint from before)

    def env_config(self, **overrides) -> dict:
        """The checkpoint's env config with ``overrides`` (nested dicts merge), for evaluation rollouts."""
        cfg = merged(self.config["env"], overrides)
        cfg.setdefault("reward_weights", {"mode": "dirichlet"})
        return cfg

    def objective_units(self) -> np.ndarray:
        """(K,) multipliers of the sub-rewards in this policy's training reward at its last frame
        (:func:`pbrl.training.ppo.objective_units`)."""
        from pbrl.training.ppo import objective_units

        return objective_units(self.config.get("algo") or {}, self.objectives, self.step).numpy().astype(np.float64)

    def make_env(self, **env_overrides):
        """The TorchRL env (with InitTracker and this policy's recurrent-state primer)."""
        from pbrl.training.env_factory import make_policy_env

        return make_policy_env(self.env_config(**env_overrides), self.actor_critic.recurrent_state_primer())


def load_policy(path: str | Path, map_location: str | torch.device = "cpu") -> PolicyBundle:
    """Rebuild the actor-critic from a checkpoint's config and load its weights (eval mode, no grad)."""
    from pbrl.training.env_factory import build_actor_critic

    state = load_checkpoint(path, map_location)
    cfg = state["config"]
    ve = (cfg.get("model") or {}).get("visual_encoder") or {}
    if ve.get("name") == "clip_rn50" and ve.get("weights") is not None:
        # the checkpoint holds the trunk's tensors: no need for the RN50 file it was trained from
        cfg = {**cfg, "model": {**cfg["model"], "visual_encoder": {**ve, "weights": None}}}
    actor_critic, objectives = build_actor_critic(cfg)
    check_compatible(state, actor_critic)
    actor_critic.load_state_dict(state["model"])
    actor_critic.eval().requires_grad_(False)
    return PolicyBundle(
        actor_critic=actor_critic,
        config=cfg,
        task=cfg["env"]["task"],
        objectives=list(objectives),
        step=int(state["counters"].get("frames", 0)),
        sha256=file_sha256(state["path"]),
        path=state["path"],
        software=(state.get("extra") or {}).get("software"),
    )
