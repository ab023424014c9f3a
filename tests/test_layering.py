"""The package's one-way import order, read from every module's source (``ast``; nothing is imported).

    commands (pbrl.commands, pbrl.cli)
      → serve → preferences → data → evaluation      (the library's user-facing packages)
      → training
      → envs → modules

An arrow is "may import": a package may import any package to its right, never one to its left.
The edges that exist today and are therefore allowed inside the middle group: serve imports
preferences, data and evaluation (labelling, recording, house maps); preferences imports data
(datasets of episodes) and evaluation (policy rollouts); data imports evaluation (``pbrl record``'s
rollouts). envs imports modules (the simplex check of reward weights). Everyone may import
:mod:`pbrl.configs` (the configs and their plain-dict helpers), :mod:`pbrl.kernels` (the CPU
kernels' dispatch caps, which the root package sets at import) and the root ``pbrl`` package.

Besides, no library package imports ``hydra`` or ``omegaconf``: library functions take plain dicts,
and only :mod:`pbrl.configs` and the commands deal with Hydra's config objects.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1] / "pbrl"

#: package -> the packages it may import (besides itself, ``pbrl.configs`` and the root ``pbrl``)
ORDER = ["commands", "serve", "preferences", "data", "evaluation", "training", "envs", "modules"]
ALLOWED = {pkg: set(ORDER[i + 1 :]) for i, pkg in enumerate(ORDER)}
ALLOWED["cli"] = {p for p in ORDER if p != "commands"} | {"commands"}
ALLOWED["configs"] = set()
ALLOWED["kernels"] = set()  # the CPU kernels' dispatch caps, set when pbrl is imported: imports no package
EVERYONE = {"configs", "kernels", "pbrl"}
LIBRARY = {"serve", "preferences", "data", "evaluation", "training", "envs", "modules"}
CONFIG_LIBRARIES = {"hydra", "omegaconf"}


def package_of(module: str) -> str:
    """``pbrl.training.ppo`` -> ``training``; ``pbrl.cli`` -> ``cli``; ``pbrl`` -> ``pbrl``."""
    parts = module.split(".")
    return parts[1] if len(parts) > 1 else "pbrl"


def imported_modules(module: str, source: str, is_package: bool = False) -> list[tuple[int, str]]:
    """Every module ``source`` imports (also inside functions), relative imports resolved, with line numbers."""
    found = []
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.Import):
            found += [(node.lineno, a.name) for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = module.split(".") if is_package else module.split(".")[:-1]
                base = base[: len(base) - (node.level - 1)]
                target = ".".join(base + ([node.module] if node.module else []))
            else:
                target = node.module or ""
            found.append((node.lineno, target))
            if target == "pbrl":  # ``from pbrl import training``: a package, not a name
                found += [(node.lineno, f"pbrl.{a.name}") for a in node.names if (ROOT / a.name).is_dir()]
    return found


def violations(module: str, source: str, is_package: bool = False) -> list[str]:
    """The imports of ``module`` against the order (and of Hydra's config libraries in the library)."""
    pkg = package_of(module)
    bad = []
    for line, target in imported_modules(module, source, is_package):
        top = target.split(".")[0]
        if pkg in LIBRARY and top in CONFIG_LIBRARIES:
            bad.append(f"{module}:{line} imports {target} (library functions take plain dicts)")
        if top != "pbrl":
            continue
        dep = package_of(target)
        if dep == pkg or dep in EVERYONE:
            continue
        if dep not in ALLOWED[pkg]:
            bad.append(f"{module}:{line} imports {target} ({pkg} may not import {dep})")
    return bad


def modules() -> list[tuple[str, Path]]:
    out = []
    for path in sorted(ROOT.rglob("*.py")):
        parts = path.relative_to(ROOT.parent).with_suffix("").parts
        out.append((".".join(parts[:-1] if parts[-1] == "__init__" else parts), path))
    return out


def test_every_module_belongs_to_a_known_package():
    unknown = sorted({package_of(m) for m, _ in modules()} - set(ALLOWED) - EVERYONE)
    assert not unknown, f"packages the layering does not place: {unknown} (add them to ORDER)"


def test_imports_follow_the_one_way_order():
    bad = [v for m, path in modules() for v in violations(m, path.read_text(), path.name == "__init__.py")]
    assert not bad, "imports against the package order:\n" + "\n".join(bad)


@pytest.mark.parametrize(
    "module,source",
    [
        ("pbrl.training.x", "import pbrl.evaluation.rollout"),
        ("pbrl.training.x", "def f():\n    from pbrl.evaluation import rollout"),
        ("pbrl.training.x", "from pbrl import evaluation"),
        ("pbrl.training.x", "from ..evaluation import rollout"),
        ("pbrl.modules.x", "from pbrl.envs.tasks import navigation"),
        ("pbrl.evaluation.x", "from pbrl.data.mcap_writer import EpisodeRecorder"),
        ("pbrl.serve.x", "from pbrl.cli import check_writable"),
        ("pbrl.data.x", "from pbrl.commands.common import load_config"),
        ("pbrl.preferences.x", "from omegaconf import DictConfig"),
    ],
)
def test_the_checker_catches_a_backward_import(module, source):
    assert violations(module, source)


def test_the_checker_allows_the_forward_order():
    ok = "import pbrl.training.ppo\nfrom pbrl.configs import to_plain\nfrom pbrl.modules.simplex import x\nimport pbrl"
    assert violations("pbrl.evaluation.x", ok) == []
    assert violations("pbrl.cli", "from pbrl.commands import eval\nfrom omegaconf import OmegaConf") == []
    assert violations("pbrl.envs.x", "from . import tasks\nfrom .tasks import navigation") == []
