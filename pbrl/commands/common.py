"""What every command shares: composing a config, running a Hydra app on an argument list, checking
the config before Hydra writes its run dir, and the per-process setup (logging, torch threads)."""

from __future__ import annotations

import importlib
import json
import logging
import os
import sys
from pathlib import Path

from hydra.errors import ConfigCompositionException
from hydra.experimental.callback import Callback
from omegaconf import DictConfig, OmegaConf, open_dict

from pbrl.configs import to_plain

if not OmegaConf.has_resolver("pbrl.parent"):  # the run dir of commands whose output is one file
    OmegaConf.register_new_resolver("pbrl.parent", lambda path: str(Path(str(path)).parent))


class UsageError(ValueError):
    """A mistake in what the user asked for (reported as one line, exit code 2)."""


def one_line(text: str) -> str:
    """``text`` on one line: its non-empty lines joined, Hydra's "set HYDRA_FULL_ERROR" hint dropped."""
    lines = [ln.strip() for ln in str(text).splitlines() if ln.strip() and "HYDRA_FULL_ERROR" not in ln]
    return " ".join(lines) or "error"


def load_config(name: str, overrides: list[str]) -> DictConfig:
    """Compose ``pbrl/configs/<name>.yaml`` with ``overrides`` (struct: an unknown key is an error
    naming it). For a stage of another command and for tests; the commands get theirs from Hydra."""
    from hydra import compose, initialize_config_module
    from hydra.core.global_hydra import GlobalHydra

    running = GlobalHydra.instance().hydra if GlobalHydra.instance().is_initialized() else None
    if running is not None:  # inside a command's Hydra job (the demo's stages): set it aside meanwhile
        GlobalHydra.instance().clear()
    try:
        with initialize_config_module(config_module="pbrl.configs", version_base="1.3"):
            try:
                cfg = compose(config_name=name, overrides=[str(o) for o in overrides])
            except ConfigCompositionException as e:
                cause = e.__cause__ or e
                raise SystemExit(f"pbrl: bad override for '{name}': {one_line(str(cause))}") from None
    finally:
        if running is not None:
            GlobalHydra.instance().clear()
            GlobalHydra.instance().initialize(running)
    OmegaConf.set_struct(cfg, True)
    return cfg


def set_torch_threads(value) -> int:
    """``torch_threads`` of a command config: null/0/"auto" = every core this process may use."""
    import torch

    if value in (None, 0, "auto"):
        n = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1)
    else:
        try:
            n = int(value)
        except (TypeError, ValueError):
            raise UsageError(f"torch_threads must be a positive integer or null (all cores), got {value!r}") from None
        if n < 1:
            raise UsageError(f"torch_threads must be a positive integer or null (all cores), got {value!r}")
    torch.set_num_threads(n)
    return n


class _StderrHandler(logging.StreamHandler):
    """A handler writing to whatever ``sys.stderr`` is at the time (tests and the demo swap it)."""

    def __init__(self):
        super().__init__(sys.stderr)

    @property
    def stream(self):
        return sys.stderr

    @stream.setter
    def stream(self, value):
        pass


def configure_logging(level: int = logging.INFO) -> None:
    """Diagnostics of the ``pbrl.*`` loggers on stderr as ``LEVEL logger: message`` (once per process).
    ``train`` has Hydra's logging instead; results and progress bars are not logged."""
    logger = logging.getLogger("pbrl")
    if not any(isinstance(h, _StderrHandler) for h in logger.handlers):
        handler = _StderrHandler()
        handler.setFormatter(logging.Formatter("%(levelname)s %(name)s: %(message)s"))
        logger.addHandler(handler)
    logger.setLevel(level)
    logger.propagate = False  # not twice where the root logger has handlers too (Hydra's, after a train run)


def start(cfg) -> dict:
    """The setup of a command's job: quiet renderer, pbrl logging, torch threads; ``cfg`` as plain dicts."""
    os.environ.setdefault("MS_RENDERER_LOG_LEVEL", "error")
    configure_logging()
    c = to_plain(cfg)
    set_torch_threads(c.get("torch_threads"))
    return c


def print_result(result) -> None:
    """A command's result on stdout as JSON (what ``pbrl <command>`` has always printed)."""
    print(json.dumps(result, indent=1, default=str), flush=True)


def check_checkpoint_files(paths) -> None:
    """Each checkpoint exists and is a checkpoint pbrl can read safely (``load_checkpoint``'s errors)."""
    from pbrl.training.checkpoint import load_checkpoint

    for p in paths:
        if not Path(str(p)).exists():
            raise FileNotFoundError(f"checkpoint {p} does not exist")
        load_checkpoint(p, mmap=True)  # readable and safe: the tensors are not read here


def as_list(x) -> list:
    """A config value that is one item, a list of them, or null."""
    if x is None or x == "":
        return []
    return list(x) if isinstance(x, (list, tuple)) else [x]


class _CheckFailed(BaseException):
    """Carries a check's exception past Hydra's callback runner, which turns an ``Exception`` into a warning."""

    def __init__(self, error: BaseException):
        super().__init__(str(error))
        self.error = error


class CheckFirst(Callback):
    """Run the command's ``check(config)`` before Hydra makes the run dir (``hydra.callbacks`` of each
    command config but train's): a user error then leaves nothing behind. In a multirun each job is
    checked by the library function it calls, inside its own output dir."""

    def on_run_start(self, config: DictConfig, config_name: str | None = None, **kwargs) -> None:
        task = config.copy()
        with open_dict(task):
            del task["hydra"]
        try:
            importlib.import_module(f"pbrl.commands.{config_name}").check(to_plain(task))
        except Exception as e:
            raise _CheckFailed(e) from None


class _without_hydra_job_banner:
    """Drop the line "Error executing job with overrides: [...]" that Hydra writes to stderr before it
    re-raises a failed job's exception (which is then reported as one line); everything else passes."""

    BANNER = "Error executing job with overrides:"

    def __enter__(self):
        self.stream = sys.stderr
        outer = self

        class Filter:
            def write(self, text):
                if text.startswith(outer.BANNER):
                    return len(text)
                return outer.stream.write(text)

            def __getattr__(self, name):
                return getattr(outer.stream, name)

        sys.stderr = Filter()
        return self

    def __exit__(self, *exc):
        sys.stderr = self.stream
        return False


def composition_detail(e: BaseException) -> str:
    """A Hydra composition error's message with the OmegaConf error under it ("Error merging override
    algo.lr=abc" says which override, the chained error says why: the schema's type or key)."""
    inner = e.__cause__ or e.__context__
    return f"{e}: {inner}" if inner is not None and str(inner) not in str(e) else str(e)


def run_app(app, name: str, argv: list[str], *, raise_errors: bool = True) -> int:
    """Run the ``@hydra.main`` function ``app`` with ``argv`` as its command line (``-m``, ``--cfg job``,
    ``--help`` included). ``raise_errors``: a failing job raises its exception as it is (not Hydra's
    report and exit 1), so :mod:`pbrl.cli` reports it as one line and Python callers can catch it."""
    saved_argv, saved_env = sys.argv, os.environ.get("HYDRA_FULL_ERROR")
    sys.argv = [f"pbrl {name}", *argv]
    if raise_errors:
        os.environ["HYDRA_FULL_ERROR"] = "1"
    failed = None
    try:
        if raise_errors:
            with _without_hydra_job_banner():
                app()
        else:
            app()
    except _CheckFailed as e:
        failed = e.error
    except ConfigCompositionException as e:  # as load_config says it: a message naming the override
        if not raise_errors:
            raise
        failed = SystemExit(f"pbrl: bad override for '{name}': {one_line(composition_detail(e))}")
    finally:
        sys.argv = saved_argv
        if saved_env is None:
            os.environ.pop("HYDRA_FULL_ERROR", None)
        else:
            os.environ["HYDRA_FULL_ERROR"] = saved_env
    if failed is not None:
        raise failed
    return 0
