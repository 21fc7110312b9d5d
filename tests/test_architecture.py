"""The folders are the architecture: read every module's imports (statically) and check that the
package has no import circle, that the pure search (core/) depends on nothing but the padded
problem, and that device and process code lives in parallel/."""

import ast
import io
import tokenize
from pathlib import Path

PACKAGE = Path(__file__).resolve().parent.parent / "jaxsat"


def _module_name(path: Path) -> str:
    rel = path.relative_to(PACKAGE.parent).with_suffix("")
    parts = list(rel.parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def _imports() -> dict[str, set[str]]:
    """{module: jaxsat modules it imports (at any depth of its body)}."""
    graph: dict[str, set[str]] = {}
    modules = {_module_name(p) for p in PACKAGE.rglob("*.py")}
    for path in PACKAGE.rglob("*.py"):
        name = _module_name(path)
        package = name if path.name == "__init__.py" else name.rsplit(".", 1)[0]
        found = set()
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.ImportFrom):
                if node.level:
                    base = package.split(".")
                    base = base[: len(base) - node.level + 1]
                    target = ".".join(base + ([node.module] if node.module else []))
                else:
                    target = node.module or ""
                for alias in node.names:  # `from . import env` names a module
                    if f"{target}.{alias.name}" in modules:
                        found.add(f"{target}.{alias.name}")
                found.add(target)
            elif isinstance(node, ast.Import):
                found.update(a.name for a in node.names)
        graph[name] = {m for m in found if m in modules and m != name}
    return graph


def _top_level_imports(path: Path) -> set[str]:
    """Modules imported at module level (not inside functions): what importing it pulls in."""
    out = set()
    for node in ast.parse(path.read_text()).body:
        if isinstance(node, ast.ImportFrom):
            out.add(("." * node.level) + (node.module or ""))
        elif isinstance(node, ast.Import):
            out.update(a.name for a in node.names)
    return out


def test_no_import_circle():
    graph = _imports()
    state: dict[str, int] = {}

    def visit(m, stack):
        state[m] = 1
        for n in sorted(graph[m]):
            # a package's __init__ importing its own sub-modules is not a circle
            if n.startswith(m + "."):
                continue
            if state.get(n) == 1:
                cycle = stack[stack.index(n):] + [n] if n in stack else [m, n]
                raise AssertionError(f"import circle: {' -> '.join(cycle)}")
            if not state.get(n):
                visit(n, stack + [n])
        state[m] = 2

    for m in sorted(graph):
        if not state.get(m):
            visit(m, [m])


def _code(path: Path) -> str:
    """The file's code without strings and comments (help texts may name anything)."""
    tokens = tokenize.generate_tokens(io.StringIO(path.read_text()).readline)
    return " ".join(t.string for t in tokens if t.type not in (tokenize.STRING, tokenize.COMMENT))


def test_core_is_pure_search():
    graph = _imports()
    allowed = {"jaxsat.problem", "jaxsat.instance", "jaxsat.errors", "jaxsat.numerics"}
    for m, deps in graph.items():
        if m.startswith("jaxsat.core"):
            outside = {d for d in deps if not d.startswith("jaxsat.core") and d != "jaxsat"} - allowed
            assert not outside, (m, outside)
    for path in (PACKAGE / "core").glob("*.py"):
        text = _code(path)
        for word in ("shard_map", "axis_index", "all_gather", "Mesh", "open (", "print ("):
            assert word not in text, (path.name, word)


def test_device_and_process_code_lives_in_parallel():
    for path in PACKAGE.rglob("*.py"):
        if "parallel" in path.parts:
            continue
        text = _code(path).replace(" . ", ".")
        for word in ("jax.distributed", "axis_index", "all_gather", "shard_map", "jax_num_cpu_devices"):
            assert word not in text, (str(path.relative_to(PACKAGE)), word)


def test_cli_commands_are_short():
    tree = ast.parse((PACKAGE / "cli.py").read_text())
    for node in tree.body:
        if isinstance(node, ast.FunctionDef) and node.name.startswith("cmd_"):
            body = node.body[1:] if isinstance(node.body[0], ast.Expr) else node.body
            lines = node.end_lineno - body[0].lineno + 1
            assert lines <= 15, (node.name, lines)
