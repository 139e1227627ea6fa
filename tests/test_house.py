"""The house's import rules, read from the source with ``ast`` (docs/house.md):

* ``cosim/master/`` imports only itself, the standard library, numpy, fmpy and lxml;
* nothing imports ``cosim.cli`` except the CLI itself (the entry point ``cosim.cli:main``);
* no import cycle between modules, counting imports inside functions too (a lazy import still ties two modules).
"""
from __future__ import annotations

import ast
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("cosim", "plant", "controllers", "fmus")
MASTER_MAY_IMPORT = {"numpy", "fmpy", "lxml"}


def _module_name(path: Path) -> str:
    parts = list(path.relative_to(ROOT).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def _imports(path: Path, name: str | None = None) -> set[str]:
    """Absolute names ``path`` imports (module ``name``); ``from a import b`` counts both ``a`` and ``a.b``."""
    name = name or _module_name(path)
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    out = set()
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            out.update(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")
                base = base[:len(base) - node.level + 1]
                module = ".".join(base + ([node.module] if node.module else []))
            else:
                module = node.module
            out.add(module)
            out.update(f"{module}.{a.name}" for a in node.names)
    return out


def _sources(*packages: str) -> dict[str, Path]:
    files = {}
    for package in packages:
        for path in sorted((ROOT / package).rglob("*.py")):
            if "__pycache__" not in path.parts and "runtime" not in path.parts:  # fmus/runtime runs inside FMUs
                files[_module_name(path)] = path
    return files


MODULES = _sources(*PACKAGES)


def _local_graph() -> dict[str, set[str]]:
    return {m: {i for i in _imports(p) if i in MODULES and i != m} for m, p in MODULES.items()}


def test_the_master_imports_only_itself_stdlib_numpy_fmpy_lxml():
    offending = []
    for module, path in MODULES.items():
        if module != "cosim.master" and not module.startswith("cosim.master."):
            continue
        for imported in _imports(path):
            top = imported.split(".")[0]
            if imported == "cosim.master" or imported.startswith("cosim.master."):
                continue
            if top in sys.stdlib_module_names or top in MASTER_MAY_IMPORT or top == "__future__":
                continue
            offending.append(f"{module} imports {imported}")
    assert not offending, offending


def test_nothing_imports_the_cli():
    offending = [f"{m} imports {i}" for m, p in MODULES.items() if not (m == "cosim.cli" or m.startswith("cosim.cli."))
                 for i in _imports(p) if i == "cosim.cli" or i.startswith("cosim.cli.")]
    for folder in ("benchmarks",):
        for path in (ROOT / folder).rglob("*.py"):
            offending += [f"{path.name} imports {i}" for i in _imports(path) if i.startswith("cosim.cli.")]
    assert not offending, offending
    scripts = (ROOT / "pyproject.toml").read_text()
    assert 'upfc-cosim = "cosim.cli:main"' in scripts


def test_no_import_cycle_between_modules():
    graph = _local_graph()
    # a package's __init__ re-exporting its own modules is not a cycle between concepts: drop package -> child
    for module in graph:
        graph[module] = {i for i in graph[module] if not i.startswith(module + ".")}
    cycles, state = [], {}

    def visit(node, stack):
        state[node] = "open"
        stack.append(node)
        for nxt in sorted(graph[node]):
            if state.get(nxt) == "open":
                cycles.append(stack[stack.index(nxt):] + [nxt])
            elif nxt not in state:
                visit(nxt, stack)
        stack.pop()
        state[node] = "done"

    for node in sorted(graph):
        if node not in state:
            visit(node, [])
    assert not cycles, [" -> ".join(c) for c in cycles]


def test_the_checker_sees_a_violation(tmp_path):
    """The reader above can fail: a lazy import of the CLI and plant, and a relative import, are all seen."""
    probe = tmp_path / "probe.py"
    probe.write_text("from . import ssp\ndef f():\n    from cosim.cli import main\n    import plant\n")
    found = _imports(probe, "cosim.master.probe")
    assert {"cosim.cli", "cosim.cli.main", "plant", "cosim.master.ssp"} <= found


def _string_constants(value: str) -> list[str]:
    """``module:line`` of every string literal equal to ``value`` in cosim/ (docstrings and help texts that merely
    mention it are longer strings and do not count)."""
    found = []
    for module, path in MODULES.items():
        if module.startswith("cosim"):
            found += [f"{module}:{n.lineno}" for n in ast.walk(ast.parse(path.read_text()))
                      if isinstance(n, ast.Constant) and n.value == value]
    return found


def _step_defaults() -> list[str]:
    """``file:line`` of every place in the package and the benchmarks that writes the 1 ms default step out as a
    literal: a module constant named ``*STEP*``, ``x or 1e-3``, ``x if c else 1e-3``, ``default=1e-3``, a
    ``*step*`` argument defaulting to it (fmus/runtime runs inside the FMUs without upfc-cosim: not counted)."""
    def is_1ms(node):
        return isinstance(node, ast.Constant) and isinstance(node.value, float) and node.value == 1e-3

    found = []
    for path in [*MODULES.values(), *sorted((ROOT / "benchmarks").glob("*.py"))]:
        where = str(path.relative_to(ROOT))
        for n in ast.walk(ast.parse(path.read_text())):
            hits = []
            if isinstance(n, ast.Assign):
                hits = [is_1ms(n.value) and any("STEP" in getattr(t, "id", "").upper() for t in n.targets)]
            elif isinstance(n, ast.BoolOp):
                hits = [isinstance(n.op, ast.Or) and is_1ms(n.values[-1])]
            elif isinstance(n, ast.IfExp):
                hits = [is_1ms(n.orelse) or is_1ms(n.body)]
            elif isinstance(n, ast.keyword):
                hits = [n.arg == "default" and is_1ms(n.value)]
            elif isinstance(n, (ast.FunctionDef, ast.AsyncFunctionDef)):
                pairs = list(zip(n.args.args[len(n.args.args) - len(n.args.defaults):], n.args.defaults))
                pairs += [(a, d) for a, d in zip(n.args.kwonlyargs, n.args.kw_defaults) if d is not None]
                hits = [a.arg.lower().endswith("step") and is_1ms(d) for a, d in pairs]
            if any(hits):
                found.append(f"{where}:{n.lineno}")
    return found


def test_defaults_are_defined_once():
    """Issue 13, defect 6: the default algorithm, step and FMU folder live in one place each."""
    assert {f.split(":")[0] for f in _step_defaults()} == {"cosim/master/master.py"}, _step_defaults()
    from cosim.master.algorithms import ALGORITHMS as NAMES

    lists = [f"{path.relative_to(ROOT)}:{n.lineno}"
             for path in [*MODULES.values(), *sorted((ROOT / "benchmarks").glob("*.py"))]
             for n in ast.walk(ast.parse(path.read_text())) if isinstance(n, (ast.Tuple, ast.List, ast.Set, ast.Dict))
             and set(NAMES) <= {k.value for k in (n.keys if isinstance(n, ast.Dict) else n.elts)
                                if isinstance(k, ast.Constant)}]
    assert [f.split(":")[0] for f in lists] == ["cosim/master/algorithms.py"], lists   # the algorithm list
    from cosim.cli import report, run
    from cosim.master import master
    from cosim.master.algorithms import ALGORITHMS
    from cosim.study import runner
    from cosim.sweep.cosim_engine import default_algorithm
    from cosim.sweep.tasks import Settings

    assert [m.split(":")[0] for m in _string_constants("build/fmus")] == ["cosim.study.runner"]
    # the algorithm's name is spelled only by the algorithm (its name and the table) and the master's default
    assert {m.split(":")[0] for m in _string_constants("gauss-seidel")} == {"cosim.master.algorithms",
                                                                           "cosim.master.master"}
    assert default_algorithm() == master.DEFAULT_ALGORITHM == runner.DEFAULT_ALGORITHM
    assert Settings().step == runner.DEFAULT_STEP == master.DEFAULT_STEP
    assert run.ALGORITHMS is ALGORITHMS
    import argparse

    for module in (run, report):
        parser = argparse.ArgumentParser()
        module.add_arguments(parser)
        args = parser.parse_args([])
        assert args.fmu_dir == str(runner.DEFAULT_FMU_DIR)
    assert args.step == master.DEFAULT_STEP  # report's --step


def test_no_start_method_is_hard_coded():
    """Issue 13, defect 8: no ``get_context("fork")`` (unsafe with threads, absent on Windows) in the package."""
    forced = [f"{m}:{n.lineno}" for m, p in MODULES.items() for n in ast.walk(ast.parse(p.read_text()))
              if isinstance(n, ast.Call) and getattr(n.func, "attr", getattr(n.func, "id", None)) in
              ("get_context", "set_start_method") and any(isinstance(a, ast.Constant) and a.value == "fork"
                                                           for a in n.args)]
    assert not forced, forced


def test_the_master_does_not_import_fmu_code_outside_compat():
    """Issue 13, defect 7: only cosim/master/compat/ may import an FMU's module or touch sys.path."""
    offending = []
    for module, path in MODULES.items():
        if not module.startswith("cosim.master") or module.startswith("cosim.master.compat"):
            continue
        for n in ast.walk(ast.parse(path.read_text())):
            if isinstance(n, ast.Attribute) and n.attr == "path" and getattr(n.value, "id", None) == "sys":
                offending.append(f"{module}:{n.lineno} sys.path")
            if isinstance(n, ast.Call) and getattr(n.func, "attr", None) == "import_module":
                own = ast.unparse(n.args[0]).lstrip("f").strip("'\"").startswith("cosim.master.")
                if not own:  # the package's lazy exports import its own modules; anything else is FMU code
                    offending.append(f"{module}:{n.lineno} import_module({ast.unparse(n.args[0])})")
    assert not offending, offending


def test_references_in_code_and_docs_exist():
    """Issue 13, defect 9: every ``cosim.…`` dotted name and every ``docs/….md`` path that the package, the docs,
    the tests and the benchmarks mention exists (cosim.manipulators and docs/interface.md did not)."""
    import importlib
    import re

    texts = [p for p in MODULES.values()] + sorted((ROOT / "docs").glob("*.md")) + [ROOT / "README.md"] + \
        [p for p in sorted((ROOT / "tests").glob("*.py")) if p.name != "test_house.py"] + \
        sorted((ROOT / "benchmarks").glob("*.py"))
    missing = []
    for path in texts:
        text = path.read_text()
        for doc in set(re.findall(r"\bdocs/[\w/-]+\.md\b", text)):
            if not (ROOT / doc).is_file():
                missing.append(f"{path.relative_to(ROOT)}: {doc}")
        for name in set(re.findall(r"`~?(cosim(?:\.\w+)+)(?:\([^`]*\))?`", text)):  # quoted names, not code
            parts = name.split(".")
            for cut in range(len(parts), 0, -1):  # the longest importable prefix, then attributes on it
                try:
                    obj = importlib.import_module(".".join(parts[:cut]))
                except ImportError:
                    continue
                for attr in parts[cut:]:
                    fields = getattr(obj, "__dataclass_fields__", {})
                    if attr in fields:
                        break           # a dataclass field (an instance attribute)
                    if not hasattr(obj, attr):
                        missing.append(f"{path.relative_to(ROOT)}: {name}")
                        break
                    obj = getattr(obj, attr)
                break
    assert not missing, sorted(set(missing))
