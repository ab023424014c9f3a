"""The benchmark and diagnostic scripts (benchmarks/, scripts/) are not imported by the suite, so a moved library name would break them
silently (it did once: pbrl.preferences.simplex → pbrl.modules.simplex). Resolve every ``pbrl`` name
they import, from their sources."""

import ast
import importlib
from pathlib import Path

import pytest

ROOT = Path(__file__).parent.parent
BENCHMARKS = sorted((ROOT / "benchmarks").glob("*.py")) + sorted((ROOT / "scripts").glob("*.py"))


@pytest.mark.parametrize("script", BENCHMARKS, ids=lambda p: p.name)
def test_benchmark_imports_resolve(script):
    tree = ast.parse(script.read_text(), filename=str(script))
    missing = []
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom) and node.module and node.module.split(".")[0] == "pbrl":
            try:
                module = importlib.import_module(node.module)
            except ModuleNotFoundError:
                missing.append(node.module)
                continue
            missing += [f"{node.module}.{a.name}" for a in node.names if not hasattr(module, a.name)]
        elif isinstance(node, ast.Import):
            for a in node.names:
                if a.name.split(".")[0] == "pbrl":
                    try:
                        importlib.import_module(a.name)
                    except ModuleNotFoundError:
                        missing.append(a.name)
    assert not missing, f"{script.name} imports names that do not exist: {missing}"
