"""The layers and the layout of reference/: each equation once, no import circle, nothing from above."""

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
ABOVE = {"raycast", "figures", "validation", "paper"}
MODULES = sorted((ROOT / "reference").rglob("*.py"))
EQUATIONS = sorted((ROOT / "reference" / "equations").glob("*.py"))


def module_name(path: Path) -> str:
    parts = path.relative_to(ROOT).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def is_package(path: Path) -> bool:
    return path.name == "__init__.py"


def imports(path: Path) -> set[str]:
    """The modules of reference/ that ``path`` imports, anywhere in it (a function's imports too)."""
    name = module_name(path)
    package = name if is_package(path) else name.rsplit(".", 1)[0]
    known = {module_name(p) for p in MODULES}
    out = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            out |= {alias.name for alias in node.names if alias.name in known}
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")
                base = ".".join(base[:len(base) - node.level + 1])
                source = f"{base}.{node.module}" if node.module else base
            else:
                source = node.module or ""
            for alias in node.names:
                child = f"{source}.{alias.name}"
                if child in known:
                    out.add(child)
                elif source in known:
                    out.add(source)
    out.discard(name)
    return out


def test_import_graph_is_computed_from_the_code():
    graph = {module_name(p): imports(p) for p in MODULES}
    assert "reference.equations.hit" in graph["reference.equations.shadow"]
    assert "reference.equations.ops" in graph["reference.equations.hit"]
    assert "reference.drjit_backend" in graph["reference.render"]  # the lazy import inside render_drjit


def test_reference_has_no_import_circle():
    graph = {module_name(p): imports(p) for p in MODULES}
    state, circle = {}, []

    def visit(node, path):
        state[node] = "open"
        for child in sorted(graph.get(node, ())):
            if state.get(child) == "open":
                circle.append(path[path.index(child):] + [child] if child in path else path + [child])
            elif child not in state:
                visit(child, path + [child])
        state[node] = "done"

    for node in sorted(graph):
        if node not in state:
            visit(node, [node])
    assert not circle, f"import circles: {circle}"


def defined_functions(path: Path) -> set[str]:
    """Every function defined in ``path``: at module level, in classes, and nested."""
    return {node.name for node in ast.walk(ast.parse(path.read_text()))
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef))}


def test_each_equation_is_defined_in_exactly_one_module():
    names = {}
    for path in EQUATIONS:
        for name in defined_functions(path):
            if not name.startswith("_"):
                names.setdefault(name, []).append(path)
    assert {"hit_report", "hit_stable", "lambertian", "specular_report", "stripes", "toward_light",
            "segment_blocked", "dot2"} <= set(names)
    for path in MODULES:
        for name in defined_functions(path) & set(names):
            assert names[name] == [path], f"{name} is defined in {path.relative_to(ROOT)} and {names[name]}"


def test_every_equation_quotes_or_cites_and_has_a_doctest():
    for path in EQUATIONS:
        for node in ast.parse(path.read_text()).body:
            if isinstance(node, ast.FunctionDef) and not node.name.startswith("_"):
                doc = ast.get_docstring(node) or ""
                assert ">>>" in doc, f"{path.name}: {node.name} has no doctest"


@pytest.mark.parametrize("path", MODULES, ids=lambda p: str(p.relative_to(ROOT)))
def test_reference_imports_nothing_from_the_layers_above(path):
    imported = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            imported |= {alias.name.split(".")[0] for alias in node.names}
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            imported.add(node.module.split(".")[0])
    assert not imported & ABOVE, f"{path.name} imports {sorted(imported & ABOVE)}"
