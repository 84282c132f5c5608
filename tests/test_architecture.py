"""The package's imports run one way: down the layers of ``singlib/__init__.py``, with no cycle.

Every module's imports are read from its source (module level and inside functions), so an import hidden in a
function cannot hide a cycle. An import inside a function is allowed only for a third-party module, or for a
singlib module that needs torch (it or what it imports: the learning layer, which the CLI's start, the course and
the world's notebooks do without), and only with a comment on its line or the line above saying why.
"""

import ast
import re
import sys
from pathlib import Path

import pytest

from singlib import LAYERS

PACKAGE = Path(__file__).resolve().parents[1] / "singlib"
MODULES = sorted([p.stem for p in PACKAGE.glob("*.py") if p.stem != "__init__"]
                 + [p.name for p in PACKAGE.iterdir() if (p / "__init__.py").is_file()])
"""singlib's modules: its files and its sub-packages (``exercises``), a sub-package being one module of a layer."""
LAYER_OF = {module: depth for depth, (_, modules) in enumerate(LAYERS) for module in modules}


def files_of(module: str) -> list[Path]:
    """The source files of a module: its file, or every file of a sub-package."""
    if (PACKAGE / module).is_dir():
        return sorted((PACKAGE / module).rglob("*.py"))
    return [PACKAGE / f"{module}.py"]


def imports_of(module: str) -> list[tuple[str, str, bool]]:
    """(imported singlib module or third-party top name, 'file:line', inside a function) for every import of a
    module (every file of a sub-package; imports between the files of one sub-package are its own business)."""
    found = []
    for path in files_of(module):
        in_package = path.parent != PACKAGE               # a file of a sub-package: '..' is singlib
        top_level = 2 if in_package else 1
        where = path.relative_to(PACKAGE.parent).as_posix()
        tree = ast.parse(path.read_text(encoding="utf-8"))

        def visit(node, in_function, where=where, top_level=top_level, in_package=in_package):
            for child in ast.iter_child_nodes(node):
                if isinstance(child, ast.If) and getattr(child.test, "id", None) == "TYPE_CHECKING":
                    continue                                 # for type checkers only: never imported at run time
                inside = in_function or isinstance(child, (ast.FunctionDef, ast.AsyncFunctionDef, ast.Lambda))
                line = f"{where}:{getattr(child, 'lineno', 0)}"
                if isinstance(child, ast.ImportFrom):
                    if child.level == top_level and child.module:            # from .x import y (..x in a package)
                        found.append((child.module.split(".")[0], line, in_function))
                    elif child.level == top_level:                           # from . import x, y
                        found.extend((alias.name, line, in_function) for alias in child.names)
                    elif child.level and in_package and child.level < top_level:
                        pass                                                 # a sibling in the same sub-package
                    elif child.module and child.module.split(".")[0] == "singlib":
                        rest = child.module.split(".")[1:]
                        names = rest[:1] or [alias.name for alias in child.names]
                        found.extend((name, line, in_function) for name in names if name != module)
                    elif child.module:
                        found.append(("third-party:" + child.module.split(".")[0], line, in_function))
                elif isinstance(child, ast.Import):
                    for alias in child.names:
                        parts = alias.name.split(".")
                        if parts[0] == "singlib":
                            name = parts[1] if len(parts) > 1 else "__init__"
                            if name != module:
                                found.append((name, line, in_function))
                        else:
                            found.append(("third-party:" + parts[0], line, in_function))
                visit(child, inside)

        visit(tree, False)
    return found


def test_every_module_has_a_layer():
    assert sorted(LAYER_OF) == MODULES, "singlib.LAYERS must list every module exactly once"
    assert len(LAYER_OF) == sum(len(m) for _, m in LAYERS), "a module is listed in two layers"


@pytest.mark.parametrize("module", MODULES)
def test_imports_go_down_or_sideways(module):
    for imported, line, _ in imports_of(module):
        if imported.startswith("third-party:"):
            continue
        assert imported in LAYER_OF, f"{line} imports {imported!r}, which is not in a layer"
        assert LAYER_OF[imported] <= LAYER_OF[module], (
            f"{line} imports {imported} from the layer above "
            f"({LAYERS[LAYER_OF[imported]][0]} > {LAYERS[LAYER_OF[module]][0]})")


def test_no_import_cycle():
    graph = {m: {i for i, _, _ in imports_of(m) if not i.startswith("third-party:")} for m in MODULES}
    state = {}

    def visit(node, path):
        state[node] = "open"
        for nxt in sorted(graph[node]):
            if state.get(nxt) == "open":
                cycle = [*path[path.index(nxt):], nxt]
                raise AssertionError("import cycle: " + " -> ".join(cycle))
            if nxt not in state:
                visit(nxt, [*path, nxt])
        state[node] = "done"

    for module in MODULES:
        if module not in state:
            visit(module, [module])


def needs_torch_at_import() -> set[str]:
    """The singlib modules whose import imports torch: those that import it at module level, and those that import
    one of them at module level."""
    top = {m: {i for i, _, inside in imports_of(m) if not inside} for m in MODULES}
    needing = {m for m, imported in top.items() if "third-party:torch" in imported}
    while True:
        more = {m for m, imported in top.items() if imported & needing} - needing
        if not more:
            return needing
        needing |= more


TORCH_MODULES = needs_torch_at_import()


def test_the_learning_layer_is_what_needs_torch():
    assert {"ddpg", "autoencoder", "training", "actor_input", "device"} <= TORCH_MODULES
    assert not {"env", "heuristics", "figures", "agents", "evaluation", "cli", "course", "widgets"} & TORCH_MODULES


@pytest.mark.parametrize("module", MODULES)
def test_imports_inside_functions_say_why(module):
    for imported, where, in_function in imports_of(module):
        if not in_function:
            continue
        assert imported.startswith("third-party:") or imported in TORCH_MODULES, (
            f"{where} imports singlib's {imported} inside a function: import it at the top")
        path, line = where.rsplit(":", 1)
        lines = (PACKAGE.parent / path).read_text(encoding="utf-8").splitlines()
        line = int(line)
        here, above = lines[line - 1], lines[line - 2] if line > 1 else ""
        assert "#" in here or re.match(r"\s*#", above), (
            f"{where} imports {imported.removeprefix('third-party:')} inside a function without a comment saying why")


def test_the_checker_sees_a_hidden_upward_import(tmp_path, monkeypatch):
    """The test above would catch an upward import hidden in a function (this is the case it exists for)."""
    fake = tmp_path / "singlib"
    fake.mkdir()
    (fake / "geometry.py").write_text("def f():\n    from .reproduce import PAPER  # sneaky\n    return PAPER\n",
                                      encoding="utf-8")
    monkeypatch.setattr(sys.modules[__name__], "PACKAGE", fake)
    found = imports_of("geometry")
    assert found == [("reproduce", "singlib/geometry.py:2", True)]
    assert LAYER_OF["reproduce"] > LAYER_OF["geometry"]


def test_a_sub_package_is_read_file_by_file():
    """singlib.exercises is a package: its files' imports of singlib ('..') count, those between its files not."""
    found = {(imported, where.split(":")[0]) for imported, where, _ in imports_of("exercises")}
    assert ("stats", "singlib/exercises/ch08_statistics.py") in found
    assert ("files", "singlib/exercises/framework.py") in found
    assert not any(imported in ("framework", "scenes", "exercises") for imported, _ in found)
