"""Run logging: metrics.csv (rewritten atomically as columns appear) and TensorBoard.

TensorBoard's event files are the one exception to atomic writes: tensorboardX appends to them
as training runs (its own record format, which TensorBoard reads up to a cut-off last record).
"""

from __future__ import annotations

import csv
import io
import math
import os
from typing import Any

from rzjax import atomic
from rzjax.errors import UserError


class RunLogger:
    """Collects one row per evaluation; writes ``metrics.csv`` and TensorBoard.

    ``rows`` are earlier rows to keep (a resumed run's rows up to its checkpoint); ``header``
    is the CSV's comment line (task, reward, seed, reward model).
    """

    def __init__(self, out_dir: str, header: str, rows: list[dict[str, float]] | None = None):
        os.makedirs(out_dir, exist_ok=True)
        self.out_dir = out_dir
        self.header = header
        self.rows: list[dict[str, float]] = list(rows or [])
        self.csv_path = os.path.join(out_dir, "metrics.csv")
        from tensorboardX import SummaryWriter  # local: heavy import

        self._tb = SummaryWriter(os.path.join(out_dir, "tb"))
        self._tb.add_text("run", header, 0)
        self._write_csv()

    def log(self, step: int, metrics: dict[str, Any]) -> dict[str, float]:
        """Append a row (floats only) and flush CSV + TensorBoard."""
        row = {"step": float(step)}
        for k, v in metrics.items():
            try:
                row[k] = float(v)
            except (TypeError, ValueError):
                continue
        kept = int(self.rows[-1]["step"]) if self.rows else None
        self.rows.append(row)
        for k, v in row.items():
            if k != "step" and math.isfinite(v):
                self._tb.add_scalar(k, v, int(step))
        self._tb.flush()
        try:
            self._write_csv()
        except OSError as e:  # a full disk: the file on disk is the previous, whole one
            upto = f"its rows up to step {kept}" if kept is not None else "no rows yet"
            raise UserError(f"cannot write {self.csv_path} ({e.strerror or e}); it keeps {upto}: "
                            "free space, then resume the run") from e
        return row

    def _write_csv(self):
        cols = ["step"] + sorted({k for r in self.rows for k in r} - {"step"})
        buf = io.StringIO()
        buf.write(f"# {self.header}\n")
        w = csv.DictWriter(buf, fieldnames=cols, restval="")
        w.writeheader()
        w.writerows(self.rows)
        atomic.write_text(self.csv_path, buf.getvalue())

    def close(self):
        """Flush and close TensorBoard."""
        self._tb.close()


def read_csv(path: str) -> list[dict[str, float]]:
    """Rows of a ``metrics.csv`` written by ``RunLogger``; a damaged row raises ValueError."""
    with open(path) as f:
        lines = [ln for ln in f if not ln.startswith("#")]
    reader = csv.DictReader(lines)
    rows = []
    for n, r in enumerate(reader, start=2):
        if None in r or None in r.values():
            raise ValueError(f"{path}: row {n} has {'more' if None in r else 'fewer'} fields "
                             f"than the header (a damaged file); delete the row or the run")
        try:
            row = {k: float(v) for k, v in r.items() if v != ""}
        except ValueError as e:
            raise ValueError(f"{path}: row {n} is damaged ({e}); delete the row or the run") \
                from e
        if "step" not in row:
            raise ValueError(f"{path}: row {n} has no step (a damaged file)")
        rows.append(row)
    return rows
