"""Top-level exports: every name resolves to the object its module defines, lazily."""

from __future__ import annotations

import subprocess
import sys

import mtmc3d


def test_every_export_resolves_to_its_module_object():
    import importlib

    for name, module in mtmc3d._EXPORTS.items():
        assert getattr(mtmc3d, name) is getattr(importlib.import_module(module), name), name
    assert set(mtmc3d.__all__) == {"__version__", *mtmc3d._EXPORTS}
    assert {"Pipeline", "Scene", "load_config", "evaluate_aic25", "ClassPriors", "LivePipeline"} <= set(dir(mtmc3d))
    try:
        mtmc3d.no_such_name  # noqa: B018
    except AttributeError as exc:
        assert "no_such_name" in str(exc)
    else:
        raise AssertionError("unknown attribute did not raise")


def test_import_is_lazy():
    """``import mtmc3d`` (and the CLI's parser) load no numpy: ``--help`` stays fast."""
    code = ("import sys, mtmc3d; from mtmc3d import __version__; "
            "print(sorted(m for m in sys.modules if m == 'numpy' or m.startswith('mtmc3d.')))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "[]"
    code = "import sys; from mtmc3d import Scene; print('numpy' in sys.modules, 'mtmc3d.pipeline' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.split() == ["True", "False"]  # only what the name needs


def test_docs_named_in_the_sources_exist():
    """Every ``docs/....md`` / ``X.md`` a module names is a file of the project (no DESIGN.md outside it)."""
    import re
    from pathlib import Path

    root = Path(__file__).resolve().parents[1]
    missing = []
    for py in sorted((root / "src" / "mtmc3d").rglob("*.py")):
        for ref in set(re.findall(r"[\w./-]+\.md\b", py.read_text())):
            if not ((root / ref).is_file() or (root / "docs" / ref).is_file()):
                missing.append(f"{py.relative_to(root)}: {ref}")
    assert not missing, missing
