"""The package's shape: imports point one way, no circles, small modules."""

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PKG = ROOT / "cooptele"
# The layers from the top down: a module may import its own layer's modules and lower ones.
LAYERS = [
    {"cli", "__main__"},
    {"batch", "reports", "testing", "tune"},
    {"config"},
    {"sim"},
    {"control"},
    {"allocation", "master", "scenario"},
    {"model"},
    {"solver"},
    {"so3", "struct", "fileio", "errors", "_engine", "programs", "__init__"},
]
MAX_LINES = 600


def _module_name(path: Path) -> str:
    rel = path.relative_to(ROOT).with_suffix("")
    parts = list(rel.parts)
    if parts[-1] == "__init__":
        parts = parts[:-1]
    return ".".join(parts)


def _graph():
    """{module: {imported cooptele modules}}, every import statement counted (local ones too)."""
    modules = {_module_name(p): p for p in PKG.rglob("*.py")}
    graph = {}
    for name, path in modules.items():
        deps = set()
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.Import):
                targets = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
                targets = [node.module] + [f"{node.module}.{a.name}" for a in node.names]
            else:
                continue
            deps |= {t for t in targets if t in modules and t != name}
        graph[name] = deps
    return graph


def _layer(module: str) -> int:
    top = module.split(".")[1] if module.count(".") else "__init__"
    for i, layer in enumerate(LAYERS):
        if top in layer:
            return i
    raise AssertionError(f"{module}: not in any layer of tests/test_architecture.py")


def test_the_import_graph_has_no_circles():
    graph = _graph()
    seen, stack, cycles = set(), [], []

    def visit(m):
        if m in stack:
            cycles.append(stack[stack.index(m):] + [m])
            return
        if m in seen:
            return
        seen.add(m)
        stack.append(m)
        for d in sorted(graph[m]):
            # a package's __init__ importing its own submodules is its face, not a circle
            if not d.startswith(m + "."):
                visit(d)
        stack.pop()

    for m in sorted(graph):
        visit(m)
    assert not cycles, "import circles:\n" + "\n".join(" -> ".join(c) for c in cycles[:10])


def test_imports_point_down_the_layers():
    wrong = []
    for m, deps in _graph().items():
        if m == "cooptele":
            continue  # the public API re-exports from every layer
        for d in deps:
            if d != "cooptele" and _layer(d) < _layer(m):
                wrong.append(f"{m} -> {d}")
    assert not wrong, "imports that point up:\n" + "\n".join(sorted(wrong))


def test_the_product_never_imports_the_testing_module():
    users = sorted(m for m, deps in _graph().items()
                   if not m.startswith("cooptele.testing") and any(d.startswith("cooptele.testing") for d in deps))
    assert not users, users


def test_no_module_is_too_long():
    long = {str(p.relative_to(ROOT)): n for p in PKG.rglob("*.py") if (n := len(p.read_text().splitlines())) > MAX_LINES}
    assert not long, long
