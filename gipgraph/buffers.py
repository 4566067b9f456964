"""One growing buffer for the online pipeline: named columns that double when full.

A tracker appends a frame at a time to each person's stream and a batch of range rows per
update to its journal, the live network each person's same-person ranges (the newest only:
`keep_last`); all keep arrays (not lists of small objects), so memory is the data's own plus at
most as much again of headroom, and `view` is a slice, not a copy.
"""

from __future__ import annotations

import numpy as np


class Growing:
    """Columns of equal length; each column's row shape and dtype come from its first rows
    (or `dtypes`). With `keep_last`, a full buffer first drops all but its newest `keep_last`
    rows (so at least those are always there), then doubles if that is not room enough."""

    def __init__(self, dtypes: dict[str, type] | None = None, start: int = 256, keep_last: int | None = None) -> None:
        self.n, self.start, self.dtypes, self.keep_last = 0, start, dict(dtypes or {}), keep_last
        self.data: dict[str, np.ndarray] | None = None

    def __len__(self) -> int:
        return self.n

    def extend(self, **rows: np.ndarray) -> None:
        """Append rows (each column's first axis the same length)."""
        rows = {k: np.asarray(v, dtype=self.dtypes.get(k)) for k, v in rows.items()}
        m = len(next(iter(rows.values())))
        if self.data is None:
            self.data = {k: np.zeros((max(self.start, m),) + v.shape[1:], dtype=v.dtype) for k, v in rows.items()}
        elif self.n + m > len(next(iter(self.data.values()))):
            if self.keep_last is not None and self.n > self.keep_last:
                for v in self.data.values():
                    v[:self.keep_last] = v[self.n - self.keep_last:self.n].copy()
                self.n = self.keep_last
            if self.n + m > len(next(iter(self.data.values()))):
                cap = max(2 * (self.n + m), self.start)
                for k, v in self.data.items():
                    grown = np.zeros((cap,) + v.shape[1:], dtype=v.dtype)
                    grown[:self.n] = v[:self.n]
                    self.data[k] = grown
        for k, v in rows.items():
            self.data[k][self.n:self.n + m] = v
        self.n += m

    def append(self, **row) -> None:
        """Append one row."""
        self.extend(**{k: np.asarray(v, dtype=self.dtypes.get(k))[None] for k, v in row.items()})

    def view(self, name: str) -> np.ndarray:
        """The filled part of a column (a view)."""
        return self.data[name][:self.n]

    def last(self, name: str):
        return self.data[name][self.n - 1]
