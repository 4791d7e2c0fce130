"""Per-step timing numbers of a node, kept in memory and written as one ``.npz`` at shutdown.

For ``scripts/bench``: the driver logs when each step was taken and how long its answering
command took, the controller how long each tick's dynamics and QP took. Appending a few floats
per step to Python lists costs well under a microsecond; nothing is written while running.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

__all__ = ["TimingLog"]


class TimingLog:
    """Columns of per-step numbers; a no-op when ``path`` is empty.

    Args:
        path: the ``.npz`` to write at :meth:`save`; "" turns the log off.
        columns: the column names, in the order :meth:`add` takes them.
    """

    def __init__(self, path: str, columns: tuple[str, ...]):
        self.path = path
        self.enabled = bool(path)
        self._columns = {name: [] for name in columns}
        self._appends = [column.append for column in self._columns.values()]
        self._rows = 0

    def add(self, *values: float) -> int:
        """One row, in the order of the columns; returns its index (-1 when off)."""
        if not self.enabled:
            return -1
        for append, value in zip(self._appends, values):
            append(value)
        self._rows += 1
        return self._rows - 1

    def set(self, column: str, row: int, value: float) -> None:
        """Replace one value of a row already added (a figure known only later)."""
        if self.enabled:
            self._columns[column][row] = value

    def __len__(self) -> int:
        return self._rows

    def save(self) -> Path | None:
        """Write the columns as float64 arrays (``np.load(path)[name]``); the path, or None."""
        if not self.enabled:
            return None
        path = Path(self.path)
        path.parent.mkdir(parents=True, exist_ok=True)
        partial = path.with_name(path.name + ".partial.npz")  # a reader never sees half a file
        np.savez(partial, **{name: np.asarray(values, dtype=float) for name, values in self._columns.items()})
        partial.replace(path)
        return path
