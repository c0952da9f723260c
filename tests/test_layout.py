"""The house's layout: the README's Layout section lists the package's folders in the order their imports run,
every import (also inside functions) goes to the folder itself or one listed above it, so there is no cycle,
and no library module imports the command line."""

from __future__ import annotations

import ast
import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PKG = ROOT / "src" / "mtmc3d"


def layout_order() -> list[str]:
    text = (ROOT / "README.md").read_text(encoding="utf-8")
    section = text.split("\n## Layout\n", 1)[1].split("\n## ", 1)[0]
    return re.findall(r"^- `([a-z_]+)/`", section, flags=re.M)


def unit_of(module: str) -> str:
    """``mtmc3d.lift.boxfit`` -> ``lift``; ``mtmc3d.cli`` -> ``cli``; the package itself -> ``mtmc3d``."""
    parts = module.split(".")
    return parts[1] if len(parts) > 1 else parts[0]


def imports(path: Path) -> list[tuple[str, int]]:
    """``(imported mtmc3d module, line)`` of every import in ``path`` outside ``if TYPE_CHECKING:`` blocks."""
    tree = ast.parse(path.read_text(encoding="utf-8"))
    skip: set[int] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.If) and "TYPE_CHECKING" in ast.unparse(node.test):
            skip.update(id(n) for n in ast.walk(node))
    out = []
    for node in ast.walk(tree):
        if id(node) in skip:
            continue
        if isinstance(node, ast.ImportFrom) and node.module and node.module.split(".")[0] == "mtmc3d":
            out.append((node.module, node.lineno))
        elif isinstance(node, ast.Import):
            out += [(a.name, node.lineno) for a in node.names if a.name.split(".")[0] == "mtmc3d"]
    return out


def module_name(path: Path) -> str:
    rel = path.relative_to(PKG.parent).with_suffix("")
    parts = rel.parts[:-1] if rel.name == "__init__" else rel.parts
    return ".".join(parts)


def test_readme_layout_lists_every_folder_once():
    folders = sorted(p.name for p in PKG.iterdir() if (p / "__init__.py").is_file())
    order = layout_order()
    assert len(order) == len(set(order)), order
    assert sorted(order) == folders, "README Layout vs the tree"
    assert sorted(p.name for p in PKG.glob("*.py")) == ["__init__.py", "cli.py"]  # the rest lives in folders


def test_imports_run_one_way_and_nothing_imports_the_command_line():
    order = {u: k for k, u in enumerate(layout_order())}
    order["cli"] = len(order)  # the entry point, above everything
    bad = []
    for path in sorted(PKG.rglob("*.py")):
        src = unit_of(module_name(path))
        for target, line in imports(path):
            dst = unit_of(target)
            if dst == "mtmc3d" or src == "mtmc3d":
                continue  # the package's lazy facade (its names and __version__), not a layer
            if dst == "commands" and src not in ("cli", "commands"):
                bad.append(f"{path.relative_to(ROOT)}:{line}: library module imports {target}")
            elif order[dst] > order[src]:
                bad.append(f"{path.relative_to(ROOT)}:{line}: {src}/ imports {target} (listed below it)")
    assert not bad, "\n".join(bad)


def test_core_imports_nothing_else():
    for path in (PKG / "core").glob("*.py"):
        assert all(t.startswith("mtmc3d.core") for t, _ in imports(path)), path
