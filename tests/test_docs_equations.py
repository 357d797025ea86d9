"""docs/developing.md's equation table names code that exists.

The table "Where each equation lives" has two columns; the second holds only code spans of the form
`path.py: name, name` (the path under nsb_mujoco/, a name possibly dotted: a class's attribute, a
record's field), separated by ';'. Every name must resolve by import: a rename that leaves the table
behind fails here.
"""

from __future__ import annotations

import importlib
import re
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
DOC = ROOT / "docs" / "developing.md"
HEADING = "## Where each equation lives"
SPAN = re.compile(r"`([^`]*)`")
ENTRY = re.compile(r"^(?P<path>[a-z_][a-z0-9_]*(?:/[a-z_][a-z0-9_]*)*\.py): "
                   r"(?P<names>[A-Za-z_][\w.]*(?:, [A-Za-z_][\w.]*)*)$")
MIN_ROWS = 25  # the table had 29 rows when this test was written
MIN_NAMES = 60  # and 77 names


def split_row(line: str) -> list[str]:
    """The cells of a markdown table row, '|' inside code spans kept (the math column has |s|)."""
    cells, cell, in_code = [], "", False
    for ch in line.strip().strip("|"):
        if ch == "`":
            in_code = not in_code
        if ch == "|" and not in_code:
            cells.append(cell.strip())
            cell = ""
        else:
            cell += ch
    cells.append(cell.strip())
    return cells


def table_rows(text: str) -> list[tuple[str, str]]:
    """(equation, function cell) of each body row of the table under HEADING."""
    if HEADING not in text:
        raise AssertionError(f"{DOC.name}: no section {HEADING!r}")
    lines = text[text.index(HEADING):].splitlines()[1:]
    start = next((k for k, line in enumerate(lines) if line.startswith("|")), None)
    if start is None:
        raise AssertionError(f"{DOC.name}: no table under {HEADING!r}")
    header = split_row(lines[start])
    if header != ["equation", "function"]:
        raise AssertionError(f"{DOC.name}: the table's header is {header}, expected ['equation', 'function']")
    rows = []
    for line in lines[start + 2:]:
        if not line.startswith("|"):
            break
        cells = split_row(line)
        if len(cells) != 2:
            raise AssertionError(f"{DOC.name}: a row of {len(cells)} cells: {line}")
        rows.append((cells[0], cells[1]))
    return rows


def cell_entries(cell: str) -> list[tuple[str, list[str]]]:
    """(path, names) of each code span of a function cell; AssertionError on anything that is not of the form
    `path.py: name, name` or on text outside the spans other than ';' separators."""
    entries = []
    for span in SPAN.findall(cell):
        match = ENTRY.match(span)
        if match is None:
            raise AssertionError(f"not of the form `path.py: name, name`: `{span}`")
        entries.append((match["path"], match["names"].split(", ")))
    rest = SPAN.sub("", cell)
    if rest.strip(" ;"):
        raise AssertionError(f"text outside the code spans of a function cell: {rest.strip()!r} in {cell!r}")
    if not entries:
        raise AssertionError(f"a function cell without a name: {cell!r}")
    return entries


def resolve(path: str, name: str):
    """The object ``name`` (dotted: attributes, or a structured dtype's field) of module nsb_mujoco/``path``."""
    file = ROOT / "nsb_mujoco" / path
    if not file.is_file():
        raise AssertionError(f"no file nsb_mujoco/{path}")
    module = importlib.import_module("nsb_mujoco." + path[:-len(".py")].replace("/", "."))
    obj = module
    for depth, part in enumerate(name.split(".")):
        if isinstance(obj, np.dtype):
            if obj.names is None or part not in obj.names:
                raise AssertionError(f"nsb_mujoco/{path}: record {'.'.join(name.split('.')[:depth])} has no field "
                                     f"{part!r}")
            obj = obj.fields[part][0]
            continue
        if not hasattr(obj, part):
            raise AssertionError(f"nsb_mujoco/{path}: no {name} ({part!r} missing)")
        obj = getattr(obj, part)
    return obj


def documented_names() -> list[tuple[str, str]]:
    return [(path, name) for _, cell in table_rows(DOC.read_text(encoding="utf-8"))
            for path, names in cell_entries(cell) for name in names]


def test_the_table_is_there_and_large():
    rows = table_rows(DOC.read_text(encoding="utf-8"))
    names = documented_names()
    assert len(rows) >= MIN_ROWS, f"{len(rows)} rows found in the equation table, expected at least {MIN_ROWS}"
    assert len(names) >= MIN_NAMES, f"{len(names)} names found in the equation table, expected at least {MIN_NAMES}"


@pytest.mark.parametrize("path,name", documented_names(), ids=lambda v: v)
def test_every_name_resolves(path, name):
    resolve(path, name)


def test_the_names_cover_the_core():
    """The table names the laws' and the NSB layer's main functions (a table emptied of them fails)."""
    names = set(documented_names())
    for needed in [("core/outer.py", "task_velocity"), ("core/outer.py", "adaptive_chi"),
                   ("core/outer.py", "obstacle_task"), ("core/outer.py", "ring_task"),
                   ("core/outer.py", "radius_task"), ("core/controllers/rbf.py", "network_law")]:
        assert needed in names, f"the equation table does not name {needed[0]}: {needed[1]}"


def test_the_checks_can_fail():
    """What a wrong table would hold is refused: a missing name, a missing field, a missing file, a span of
    another form, prose in the function column."""
    with pytest.raises(AssertionError, match="no no_such_function"):
        resolve("core/outer.py", "no_such_function")
    with pytest.raises(AssertionError, match="no field"):
        resolve("core/outer.py", "OUTER.no_such_field")
    with pytest.raises(AssertionError, match="no file"):
        resolve("core/no_such_module.py", "anything")
    with pytest.raises(AssertionError, match="not of the form"):
        cell_entries("`core/outer.py`: `ring_task`")
    with pytest.raises(AssertionError, match="outside the code spans"):
        cell_entries("`core/outer.py: ring_task` (and more)")
    assert cell_entries("`core/outer.py: ring_task, Ring.gain`; `scenario.py: auto_ring_order`") == [
        ("core/outer.py", ["ring_task", "Ring.gain"]), ("scenario.py", ["auto_ring_order"])]
    assert resolve("core/outer.py", "OUTER.chi_r") == np.dtype("f8")
