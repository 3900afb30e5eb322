"""The docs stay a reference one can scan: no line of README.md or docs/**/*.md is longer than
LINE_MAX characters and no table cell longer than CELL_MAX. A paragraph is wrapped, a long cell
goes to bullets or notes under its table (the generated parameter tables of docs/interfaces.md cut
their long descriptions into notes themselves: dualarm_engine/schemas.py)."""

from __future__ import annotations

import re
from pathlib import Path

from dualarm_engine import schemas

ROOT = Path(__file__).resolve().parents[2]
LINE_MAX = 300
CELL_MAX = 200


def doc_files() -> list[Path]:
    return [ROOT / "README.md"] + sorted((ROOT / "docs").rglob("*.md"))


def table_cells(path: Path):
    """(line number, cell) of every table cell of ``path`` outside fenced code blocks."""
    fence = False
    for n, line in enumerate(path.read_text().splitlines(), 1):
        if line.lstrip().startswith(("```", "~~~")):
            fence = not fence
        elif not fence and line.lstrip().startswith("|"):
            body = line.strip().removeprefix("|").removesuffix("|")
            for cell in re.split(r"(?<!\\)\|", body):
                yield n, cell.strip()


def test_the_doc_files_are_found():
    names = {p.relative_to(ROOT).as_posix() for p in doc_files()}
    assert {"README.md", "docs/interfaces.md", "docs/architecture.md"} <= names


def test_no_doc_line_is_longer_than_the_limit():
    long = [
        f"{p.relative_to(ROOT)}:{n}: {len(line)} characters"
        for p in doc_files()
        for n, line in enumerate(p.read_text().splitlines(), 1)
        if len(line) > LINE_MAX
    ]
    assert not long, f"lines over {LINE_MAX} characters (wrap them):\n" + "\n".join(long)


def test_no_table_cell_is_longer_than_the_limit():
    long = [
        f"{p.relative_to(ROOT)}:{n}: a cell of {len(cell)} characters: {cell[:60]!r}..."
        for p in doc_files()
        for n, cell in table_cells(p)
        if len(cell) > CELL_MAX
    ]
    assert not long, (
        f"table cells over {CELL_MAX} characters (move the detail under the table):\n"
        + "\n".join(long)
    )


def test_the_parameter_table_generator_keeps_the_limits():
    assert schemas.LINE_MAX <= LINE_MAX
    assert schemas.DESCRIPTION_CELL_MAX <= CELL_MAX
    for key, block in schemas.markdown_blocks().items():
        for line in block.splitlines():
            assert len(line) <= LINE_MAX, f"block {key}: a line of {len(line)} characters"
