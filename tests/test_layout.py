"""The package's layers import one way: apps -> rl -> render, aero_fit -> physics, scenes, analysis ->
kernels, with the foundation modules (backend, errors, validation, progress, atomic) below all; the
kernels import only taichi (and each other). Every import is read from the source, function-level
ones included."""

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1] / "taichi_insect"
RANK = {"kernels": 0, "backend": 0, "errors": 0, "validation": 0, "progress": 0, "atomic": 0,
        "physics": 1, "scenes": 1, "analysis": 1, "aero_fit": 2, "render": 2, "rl": 3, "apps": 4,
        "__init__": 4, "__main__": 4, "data": 0}


def layer(module: str) -> str:
    parts = module.split(".")
    return parts[1] if len(parts) > 1 else "__init__"


def imports(path: Path):
    tree = ast.parse(path.read_text())
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            if node.module == "taichi_insect":
                yield from (f"taichi_insect.{a.name}" for a in node.names)
            elif node.module.startswith("taichi_insect."):
                yield node.module
            elif node.module.split(".")[0] == "taichi" or node.module.startswith("taichi."):
                yield "taichi"
        elif isinstance(node, ast.Import):
            for a in node.names:
                yield a.name


def test_layers_import_one_way_and_kernels_import_only_taichi():
    bad = []
    for path in ROOT.rglob("*.py"):
        rel = path.relative_to(ROOT.parent).with_suffix("")
        mod = ".".join(rel.parts)
        own = layer(mod)
        for imp in imports(path):
            if imp.startswith("taichi_insect."):
                other = layer(imp)
                if own == "kernels" and other != "kernels":
                    bad.append(f"{mod} imports {imp} (kernels import only taichi)")
                elif RANK[other] > RANK[own]:
                    bad.append(f"{mod} imports {imp} (layer {other} above {own})")
            elif own != "kernels" and imp == "taichi" and own not in ("backend",):
                bad.append(f"{mod} imports taichi (only the kernels and backend.py may)")
    assert not bad, "\n".join(sorted(bad))
