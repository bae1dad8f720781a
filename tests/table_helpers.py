"""Checks on printed tables shared by the output and report tests."""

from __future__ import annotations

import re

from uavrel.report import Table


def assert_uncut(text: str, table: Table, width: int) -> None:
    """Every line within ``width``, no "…" (rich's mark of a cut cell), and each cell whole on a
    line of its row (a table split into parts repeats the row's name in every part)."""
    lines = text.splitlines()
    assert "…" not in text, text
    assert max(len(line) for line in lines) <= width, text
    for row in table.rows:
        name = str(row[0])
        own = [line for line in lines if re.search(rf"(^|[│ ]){re.escape(name)}( |$)", line)]
        assert own, f"row {name!r} not on one line:\n{text}"
        for cell in row[1:]:
            assert any(str(cell) in line for line in own), f"{name}: {cell!r} cut or wrapped:\n{text}"
