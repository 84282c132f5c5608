"""docs/design.md's module table and the layer list of ``singlib/__init__.py`` name every module in its layer.

``singlib.LAYERS`` is the source: tests/test_architecture.py checks that it lists every module of the package
(its files and sub-packages) exactly once and that imports go down its layers. The two descriptions a reader meets
are checked against it here, so that a new module cannot be left out of them and a removed one cannot stay.
"""

import re
from pathlib import Path

import singlib
from singlib import LAYERS

ROOT = Path(__file__).resolve().parents[1]
DESIGN = ROOT / "docs" / "design.md"
LAYER_OF = {module: layer for layer, modules in LAYERS for module in modules}


def exists(module: str) -> bool:
    """A module of the package: a file singlib/NAME.py or a sub-package singlib/NAME/."""
    return (ROOT / "singlib" / f"{module}.py").is_file() or (ROOT / "singlib" / module / "__init__.py").is_file()


def design_table(text: str) -> dict[str, list[str]]:
    """The modules of design.md's table (| layer | module | concept |): module -> the layers of the rows that name
    it. A row with an empty layer cell belongs to the layer above it."""
    rows = [line for line in text.splitlines() if line.startswith("|")]
    header = [cell.strip() for cell in rows[0].strip("|").split("|")]
    assert header == ["layer", "module", "concept"], f"design.md's first table is not the module table: {header}"
    layer, found = None, {}
    for row in rows[2:]:                                   # after the header and its |---| line
        cells = [cell.strip() for cell in row.strip("|").split("|")]
        layer = cells[0] or layer
        for module in re.findall(r"`singlib\.(\w+)`", cells[1]):
            found.setdefault(module, []).append(layer)
    return found


def docstring_layers(doc: str) -> dict[str, str]:
    """The numbered list of the package docstring: layer name -> its item's text ("1. **core** -- ...")."""
    items = re.split(r"^\d+\. \*\*(\w+)\*\* -- ", doc, flags=re.MULTILINE)
    return dict(zip(items[1::2], items[2::2], strict=True))


def test_the_design_table_names_every_module_in_its_layer():
    table = design_table(DESIGN.read_text(encoding="utf-8"))
    assert not [m for m in LAYER_OF if m not in table], "modules in singlib.LAYERS missing from design.md's table"
    unknown = [m for m in table if m not in LAYER_OF or not exists(m)]
    assert not unknown, f"design.md's table names modules that do not exist: {unknown}"
    misplaced = {m: layers for m, layers in table.items() if layers != [LAYER_OF[m]]}
    assert not misplaced, f"design.md's table has these in another layer (or twice) than singlib.LAYERS: {misplaced}"


def test_the_package_docstring_names_every_module_in_its_layer():
    items = docstring_layers(singlib.__doc__)
    assert list(items) == [layer for layer, _ in LAYERS], "the docstring's layers are not LAYERS' in order"
    for module, layer in LAYER_OF.items():
        named_in = [name for name, text in items.items() if f"``{module}``" in text]
        assert named_in == [layer], f"singlib's docstring names ``{module}`` in {named_in}, LAYERS in {layer!r}"


def test_the_table_reader_sees_a_missing_or_misplaced_module():
    """The check above would catch a module left out, one in the wrong layer and one that does not exist."""
    text = DESIGN.read_text(encoding="utf-8")
    assert "stats" not in design_table(text.replace("| | `singlib.stats` |", "| | `singlib.statz` |"))
    assert design_table(text.replace("| | `singlib.stats` |", "| world | `singlib.stats` |"))["stats"] == ["world"]
    assert not exists("statz") and exists("stats") and exists("exercises")
