"""``pbrl <command> [key=value ...]``: each command is a Hydra config under pbrl/configs/ with
overrides from the command line (``pbrl render-house house.preset=robothor house.seed=3``)."""

from __future__ import annotations

import json
import os
import sys

#: command -> (config name under pbrl/configs, "module:function" taking the composed config).
COMMANDS = {
    "demo": ("demo", "pbrl.pipeline:run_pipeline"),
    "render-house": ("render_house", "pbrl.evaluation.house_tour:render_house_tour"),
    "infer": ("infer", "pbrl.preferences.infer:infer"),
    "serve": ("serve", "pbrl.serve.app:serve"),
    "eval": ("eval", "pbrl.evaluation.evaluate:run_eval"),
    "record": ("record", "pbrl.data.record:run_record"),
}

#: command -> "module:function" taking the raw argument list (Hydra apps with their own ``-m``/``--cfg``).
HYDRA_APPS = {
    "train": "pbrl.training.app:main",
}


def load_config(name: str, overrides: list[str]):
    """Compose configs/<name>.yaml with overrides; an unknown key is an error naming it."""
    from hydra import compose, initialize_config_module
    from hydra.errors import ConfigCompositionException
    from omegaconf import OmegaConf

    with initialize_config_module(config_module="pbrl.configs", version_base="1.3"):
        try:
            cfg = compose(config_name=name, overrides=overrides)
        except ConfigCompositionException as e:
            cause = e.__cause__ or e
            raise SystemExit(f"pbrl: bad override for '{name}': {cause}") from None
    OmegaConf.set_struct(cfg, True)
    return cfg


def _usage() -> str:
    return "usage: pbrl <command> [key=value ...]\ncommands: " + ", ".join([*HYDRA_APPS, *COMMANDS])


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    if not argv or argv[0] in ("-h", "--help"):
        print(_usage())
        return 0
    cmd, overrides = argv[0], argv[1:]
    if cmd in HYDRA_APPS:
        import importlib

        module, fn = HYDRA_APPS[cmd].split(":")
        return getattr(importlib.import_module(module), fn)(overrides) or 0
    if cmd not in COMMANDS:
        print(f"pbrl: unknown command {cmd!r}\n{_usage()}", file=sys.stderr)
        return 2
    os.environ.setdefault("MS_RENDERER_LOG_LEVEL", "error")
    import torch

    torch.set_num_threads(max(1, min(torch.get_num_threads(), 2)))
    config_name, target = COMMANDS[cmd]
    cfg = load_config(config_name, overrides)
    module, fn = target.split(":")
    import importlib

    result = getattr(importlib.import_module(module), fn)(cfg)
    print(json.dumps(result, indent=1, default=str))
    return 0


if __name__ == "__main__":
    sys.exit(main())
