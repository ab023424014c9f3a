"""The Hydra configs of every command (``*.yaml`` beside this file), and the two operations on config
values that the library shares: a config as plain nested dicts (:func:`to_plain`) and a config with
overrides merged in (:func:`merged`)."""

from __future__ import annotations

import copy
from collections.abc import Mapping

from pbrl.configs.schema import register as _register_schemas

_register_schemas()


def to_plain(cfg) -> dict:
    """A DictConfig (or mapping) as plain nested dicts with interpolations resolved, without Hydra's
    ``hydra`` node; a plain mapping is deep-copied, so the caller may change the result freely."""
    from omegaconf import DictConfig, OmegaConf

    if isinstance(cfg, DictConfig):
        c = OmegaConf.to_container(cfg, resolve=True)
    elif isinstance(cfg, Mapping):
        c = copy.deepcopy(dict(cfg))
    else:
        raise TypeError(f"a config must be a mapping, got {type(cfg).__name__}")
    c.pop("hydra", None)
    return c


def merged(base, overrides) -> dict:
    """``base`` with ``overrides`` merged in (``OmegaConf.merge``: nested mappings merge key by key,
    anything else replaces), as plain dicts."""
    from omegaconf import OmegaConf

    return OmegaConf.to_container(OmegaConf.merge(to_plain(base), to_plain(overrides)), resolve=True)
