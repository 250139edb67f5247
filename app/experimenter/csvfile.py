"""CSV as the exports write it: UTF-8, a header, and cells a spreadsheet, pandas and R read as
they are: a missing value is an empty cell and only that."""

from __future__ import annotations

import csv
import json
import math
from collections.abc import Iterable, Mapping, Sequence
from datetime import datetime
from pathlib import Path
from typing import IO, Any

from app.experimenter.dataset import iso

FORMULA_STARTS = ("=", "+", "-", "@", "\t", "\r")
# Whole cells pandas.read_csv reads as missing by default (its STR_NA_VALUES, less the empty
# cell) and R's "NA": a text cell that is one of them gets a leading apostrophe, as a formula
# does, so an answer "None" stays an answer when read with the readers' defaults.
MISSING_WORDS = frozenset({
    "#N/A", "#N/A N/A", "#NA", "-1.#IND", "-1.#QNAN", "-NaN", "-nan", "1.#IND", "1.#QNAN",
    "<NA>", "N/A", "NA", "NULL", "NaN", "None", "n/a", "nan", "null",
})  # fmt: skip


def text_cell(text: str) -> str:
    """A text cell as written: a leading apostrophe when a spreadsheet would run it as a formula
    or pandas or R would read it as missing."""
    return "'" + text if text.startswith(FORMULA_STARTS) or text in MISSING_WORDS else text


def cell(value: Any) -> str:
    """One CSV cell: empty for None and NaN, true/false, ISO times, JSON for structures, text
    through `text_cell`."""
    if hasattr(value, "item") and not isinstance(value, str | dict | list):
        value = value.item()  # a numpy scalar (from the analysis' frames) as its Python value
    if value is None:
        return ""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, datetime):
        return iso(value)
    if isinstance(value, float):
        return "" if math.isnan(value) else repr(value)
    if isinstance(value, int):
        return str(value)
    if isinstance(value, dict | list):
        value = json.dumps(value, ensure_ascii=False, sort_keys=True)
    return text_cell(str(value))


class CsvFile:
    """A CSV file written row by row (dicts by header name), every cell through `cell`."""

    def __init__(self, path: Path, header: Sequence[str]) -> None:
        self._file: IO[str] = path.open("w", encoding="utf-8", newline="")
        self._writer = csv.writer(self._file)
        self._header = list(header)
        self._writer.writerow(self._header)
        self.rows = 0

    def write(self, row: dict[str, Any]) -> None:
        self._writer.writerow([cell(row.get(name)) for name in self._header])
        self.rows += 1

    def close(self) -> None:
        self._file.close()


def write_csv(path: Path, header: Sequence[str], rows: Iterable[Mapping[str, Any]]) -> int:
    """A whole CSV file; returns the number of data rows."""
    out = CsvFile(path, header)
    try:
        for row in rows:
            out.write(dict(row))
    finally:
        out.close()
    return out.rows
