"""CSV as the exports write it: UTF-8, a header, and cells a spreadsheet shows as they are."""

from __future__ import annotations

import csv
import json
from collections.abc import Iterable, Mapping, Sequence
from datetime import datetime
from pathlib import Path
from typing import IO, Any

from app.experimenter.dataset import iso

FORMULA_STARTS = ("=", "+", "-", "@", "\t", "\r")


def cell(value: Any) -> str:
    """One CSV cell: empty for None, true/false, ISO times, JSON for structures; text that
    starts like a spreadsheet formula gets a leading apostrophe."""
    if value is None:
        return ""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, datetime):
        return iso(value)
    if isinstance(value, int | float):
        return repr(value) if isinstance(value, float) else str(value)
    if isinstance(value, dict | list):
        value = json.dumps(value, ensure_ascii=False, sort_keys=True)
    text = str(value)
    return "'" + text if text.startswith(FORMULA_STARTS) else text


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
