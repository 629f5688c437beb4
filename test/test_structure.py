"""The package's shape: no import circle (imports inside functions included), no module over 400 lines, the ROS-free
core importable without rclpy, and no private name used across modules."""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PACKAGE = ROOT / "stewart_lm"


def module_name(path: Path, root: Path = ROOT) -> str:
    parts = path.relative_to(root).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def imports(path: Path, root: Path = ROOT) -> set[str]:
    """The stewart_lm modules a file imports, at any depth (a function's imports too): ``from p import m`` of a
    submodule m is m, of a name in p is p."""
    name = module_name(path, root)
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    modules = {module_name(p, root) for p in (root / "stewart_lm").rglob("*.py")}
    found = set()
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            found |= {alias.name for alias in node.names if alias.name.startswith("stewart_lm")}
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                anchor = package.split(".")
                anchor = anchor[:len(anchor) - node.level + 1]
                base = ".".join([*anchor, *([base] if base else [])])
            if base.startswith("stewart_lm"):
                subs = {f"{base}.{alias.name}" for alias in node.names} & modules
                found |= subs if len(subs) == len(node.names) else {base, *subs}
    return found


def module_graph(root: Path = ROOT) -> dict[str, set[str]]:
    files = {module_name(p, root): p for p in (root / "stewart_lm").rglob("*.py")}
    return {name: {m for m in imports(path, root) if m in files and m != name} for name, path in files.items()}


def circles(graph: dict[str, set[str]]) -> list[list[str]]:
    """The import circles of a module graph (depth-first search, one per back edge)."""
    state: dict[str, int] = {}
    cycles = []

    def visit(name, stack):
        state[name] = 1
        for dep in sorted(graph[name]):
            if state.get(dep) == 1:
                cycles.append(stack[stack.index(dep):] + [dep] if dep in stack else [name, dep])
            elif dep not in state:
                visit(dep, [*stack, dep])
        state[name] = 2

    for name in sorted(graph):
        if name not in state:
            visit(name, [name])
    return cycles


def test_no_import_circle():
    assert circles(module_graph()) == []


def test_a_circle_hidden_in_a_function_is_found(tmp_path):
    """The test above sees through an import inside a function (else it could pass on a circle)."""
    (tmp_path / "stewart_lm" / "sub").mkdir(parents=True)
    (tmp_path / "stewart_lm" / "__init__.py").write_text("")
    (tmp_path / "stewart_lm" / "a.py").write_text("from .sub.b import x\n")
    (tmp_path / "stewart_lm" / "sub" / "b.py").write_text("def x():\n    from .. import a\n")
    assert circles(module_graph(tmp_path)) == [["stewart_lm.a", "stewart_lm.sub.b", "stewart_lm.a"]]


def test_no_module_over_400_lines():
    long = {str(p.relative_to(ROOT)): n for p in PACKAGE.rglob("*.py") if (n := len(p.read_text().splitlines())) > 400}
    assert not long, long


def test_the_core_imports_without_rclpy():
    """Every module outside stewart_lm.ros (and the CLI's) imports with rclpy blocked."""
    core = sorted(module_name(p) for p in PACKAGE.rglob("*.py")
                  if "ros" not in p.relative_to(PACKAGE).parts[:1] and p.name != "__main__.py")
    code = ("import sys\nclass Block:\n    def find_spec(self, name, *a):\n"
            "        if name.split('.')[0] in ('rclpy', 'rosgraph_msgs', 'sensor_msgs'):\n"
            "            raise ImportError('blocked: ' + name)\nsys.meta_path.insert(0, Block())\n"
            "import importlib\n" + "".join(f"importlib.import_module({m!r})\n" for m in core))
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT)
    assert result.returncode == 0, result.stderr


def test_no_private_name_is_used_across_modules():
    """A name with a leading underscore is imported from nowhere (what another module uses is public)."""
    used = []
    for path in [*PACKAGE.rglob("*.py"), *(ROOT / "test").glob("*.py"), *(ROOT / "benchmarks").glob("*.py")]:
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.ImportFrom) and node.module != "__future__":
                used += [f"{path.name}: {alias.name}" for alias in node.names
                         if alias.name.startswith("_") and alias.name != "__version__"]
    assert not used, used
