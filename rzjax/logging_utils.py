"""Run logging: a CSV that is rewritten as columns appear, TensorBoard, run metadata."""

from __future__ import annotations

import csv
import json
import math
import os
from typing import Any


class RunLogger:
    """Collects one row per evaluation; writes ``metrics.csv``, TensorBoard and metadata."""

    def __init__(self, out_dir: str, metadata: dict[str, Any], *, resume: bool = False):
        os.makedirs(out_dir, exist_ok=True)
        self.out_dir = out_dir
        self.metadata = metadata
        self.rows: list[dict[str, float]] = []
        self.csv_path = os.path.join(out_dir, "metrics.csv")
        if resume and os.path.exists(self.csv_path):
            self.rows = read_csv(self.csv_path)
        with open(os.path.join(out_dir, "metadata.json"), "w") as f:
            json.dump(metadata, f, indent=2, default=str)
        from tensorboardX import SummaryWriter  # local: heavy import

        self._tb = SummaryWriter(os.path.join(out_dir, "tb"))
        self._tb.add_text("metadata", json.dumps(metadata, indent=2, default=str), 0)

    def log(self, step: int, metrics: dict[str, Any]) -> dict[str, float]:
        """Append a row (floats only) and flush CSV + TensorBoard."""
        row = {"step": float(step)}
        for k, v in metrics.items():
            try:
                row[k] = float(v)
            except (TypeError, ValueError):
                continue
        self.rows.append(row)
        for k, v in row.items():
            if k != "step" and math.isfinite(v):
                self._tb.add_scalar(k, v, int(step))
        self._tb.flush()
        self._write_csv()
        return row

    def _write_csv(self):
        cols = ["step"] + sorted({k for r in self.rows for k in r} - {"step"})
        with open(self.csv_path, "w", newline="") as f:
            label = self.metadata.get("reward_model", "")
            f.write(f"# task={self.metadata.get('task')} reward={self.metadata.get('reward')} "
                    f"seed={self.metadata.get('seed')} reward_model={label}\n")
            w = csv.DictWriter(f, fieldnames=cols, restval="")
            w.writeheader()
            w.writerows(self.rows)

    def close(self):
        """Flush and close TensorBoard."""
        self._tb.close()


def read_csv(path: str) -> list[dict[str, float]]:
    """Rows of a ``metrics.csv`` written by ``RunLogger`` (comment line skipped)."""
    with open(path) as f:
        lines = [ln for ln in f if not ln.startswith("#")]
    rows = []
    for r in csv.DictReader(lines):
        rows.append({k: float(v) for k, v in r.items() if v not in ("", None)})
    return rows
