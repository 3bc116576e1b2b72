"""A study's results table: a folder of Parquet files, one per batch of finished points.

Each batch is written to a temporary name in the folder and renamed into place, so a crash
mid-write loses at most that batch and never leaves a half-written file where a reader looks;
`pyarrow.dataset` reads every batch back as one table. A point's `key` says whether it is done:
a resumed study skips the keys already present.

Example:
    >>> import tempfile, pyarrow as pa
    >>> store = Store(tempfile.mkdtemp(), pa.schema([("key", pa.string()), ("x", pa.float64())]))
    >>> _ = store.write([{"key": "a", "x": 1.0}]); sorted(store.done())
    ['a']
"""

from __future__ import annotations

import os
import uuid
from collections.abc import Iterable
from pathlib import Path
from typing import Any

import pyarrow as pa
import pyarrow.dataset as ds
import pyarrow.parquet as pq

__all__ = ["PREFIX", "Store", "read_results"]

PREFIX = "points-"
"""Batch files are `points-<uuid>.parquet`; anything else in the folder is left alone."""


class Store:
    """The results folder of one study (created if missing)."""

    def __init__(self, folder: str | Path, schema: pa.Schema) -> None:
        self.folder = Path(folder)
        self.schema = schema
        self.folder.mkdir(parents=True, exist_ok=True)

    def files(self) -> list[Path]:
        """The batch files written so far."""
        return sorted(self.folder.glob(f"{PREFIX}*.parquet"))

    def done(self) -> set[str]:
        """The keys of every point already in the table."""
        files = self.files()
        if not files:
            return set()
        table = ds.dataset([str(f) for f in files], format="parquet").to_table(columns=["key"])
        return set(table.column("key").to_pylist())

    def write(self, rows: Iterable[dict[str, Any]]) -> Path | None:
        """One batch of rows as one new file (temporary name, then renamed). None: no rows."""
        rows = list(rows)
        if not rows:
            return None
        table = pa.Table.from_pylist(rows, schema=self.schema)
        name = f"{PREFIX}{uuid.uuid4().hex}.parquet"
        tmp = self.folder / f".{name}.tmp"
        pq.write_table(table, tmp)
        os.replace(tmp, self.folder / name)
        return self.folder / name


def read_results(folder: str | Path) -> pa.Table:
    """Every batch of a results folder as one table (an empty table when there is none)."""
    files = sorted(Path(folder).glob(f"{PREFIX}*.parquet"))
    if not files:
        return pa.table({})
    return ds.dataset([str(f) for f in files], format="parquet").to_table()
