"""The import graph: no cycles, lazy imports only where commented, light scenario loading."""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PACKAGE = ROOT / "sbamp_twin"


def module_name(path: Path) -> str:
    parts = list(path.relative_to(ROOT).with_suffix("").parts)
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def _resolve(module: str, node: ast.ImportFrom, is_package: bool) -> str:
    if not node.level:
        return node.module or ""
    base = module.split(".") if is_package else module.split(".")[:-1]
    base = base[: len(base) - node.level + 1]
    return ".".join(base + ([node.module] if node.module else []))


class _Imports(ast.NodeVisitor):
    """Every import of a module (type-checking-only blocks excluded), and those in a
    function body."""

    def __init__(self, module: str, is_package: bool, known: set[str]) -> None:
        self.module, self.is_package, self.known = module, is_package, known
        self.targets: set[str] = set()
        self.in_function: list[tuple[int, str]] = []
        self.depth = 0

    def visit_If(self, node: ast.If) -> None:
        if "TYPE_CHECKING" in ast.unparse(node.test):
            for child in node.orelse:
                self.visit(child)
            return
        self.generic_visit(node)

    def visit_FunctionDef(self, node: ast.FunctionDef | ast.AsyncFunctionDef) -> None:
        self.depth += 1
        self.generic_visit(node)
        self.depth -= 1

    visit_AsyncFunctionDef = visit_FunctionDef

    def _add(self, name: str, line: int) -> None:
        if name.startswith("sbamp_twin"):
            self.targets.add(name)
        if self.depth:
            self.in_function.append((line, name))

    def visit_Import(self, node: ast.Import) -> None:
        for alias in node.names:
            self._add(alias.name, node.lineno)

    def visit_ImportFrom(self, node: ast.ImportFrom) -> None:
        base = _resolve(self.module, node, self.is_package)
        for alias in node.names:
            sub = f"{base}.{alias.name}"
            self._add(sub if sub in self.known else base, node.lineno)


def scan() -> tuple[dict[str, set[str]], dict[str, list[tuple[int, str]]], dict[str, Path]]:
    files = {module_name(p): p for p in sorted(PACKAGE.rglob("*.py"))}
    graph, lazy = {}, {}
    for name, path in files.items():
        v = _Imports(name, path.name == "__init__.py", set(files))
        v.visit(ast.parse(path.read_text(encoding="utf-8")))
        graph[name] = {t for t in v.targets if t in files and t != name}
        lazy[name] = v.in_function
    return graph, lazy, files


def find_cycle(graph: dict[str, set[str]]) -> list[str] | None:
    state: dict[str, int] = {}  # 1: on the stack, 2: done
    stack: list[str] = []

    def visit(node: str) -> list[str] | None:
        state[node] = 1
        stack.append(node)
        for nxt in sorted(graph[node]):
            if state.get(nxt) == 1:
                return [*stack[stack.index(nxt):], nxt]
            if nxt not in state and (cycle := visit(nxt)):
                return cycle
        stack.pop()
        state[node] = 2
        return None

    for node in sorted(graph):
        if node not in state and (cycle := visit(node)):
            return cycle
    return None


def test_the_package_has_no_import_cycle() -> None:
    """Function-level imports count too: a cycle hidden in a function is still a cycle."""
    graph, _, _ = scan()
    assert len(graph) > 50
    assert find_cycle(graph) is None, " -> ".join(find_cycle(graph) or [])


def test_the_cycle_finder_finds_cycles() -> None:
    assert find_cycle({"a": {"b"}, "b": {"c"}, "c": {"a"}}) == ["a", "b", "c", "a"]
    assert find_cycle({"a": {"b"}, "b": set()}) is None


def test_function_level_imports_are_commented_lazy_ones() -> None:
    """Only optional or heavy backends load inside a function, and each says why."""
    _, lazy, files = scan()
    bad = []
    for name, imports in lazy.items():
        lines = files[name].read_text(encoding="utf-8").splitlines()
        for line, target in imports:
            i = line - 1  # walk up over the import block to its comment
            while i > 0 and lines[i - 1].strip().startswith(("from ", "import ")):
                i -= 1
            said = lines[line - 1] + (lines[i - 1] if i > 0 else "")
            if "lazy" not in said and "lazily" not in said:
                bad.append(f"{name}:{line} imports {target} in a function without a "
                           "'# lazy: why' comment")
    assert not bad, "\n".join(bad)


def test_loading_a_scenario_imports_no_simulator_numba_or_controller() -> None:
    code = ("import sys; from sbamp_twin import load_scenario; "
            f"load_scenario({str(ROOT / 'scenarios' / 'exp3_loop_disturbances.yaml')!r}); "
            "heavy = [m for m in ('numba', 'mujoco', 'rerun', 'sbamp_twin.controllers.sbamp', "
            "'sbamp_twin.planning.rrt_star', 'sbamp_twin.runtime.stack') if m in sys.modules]; "
            "print(heavy)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         timeout=120, check=True).stdout.strip()
    assert out == "[]"
