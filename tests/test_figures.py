"""The pictures readers see on GitHub: README's opening figure and docs/notebooks.md's figures
exist where the pages link them, and bench/figures.py reads learning data as it says."""

import re
import sys
from pathlib import Path

import numpy as np
import pytest

REPO = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPO / "bench"))
import figures  # noqa: E402  (bench/ is not a package)


def _images(page: Path) -> list[Path]:
    return [page.parent / t for t in re.findall(r"!\[[^\]]*\]\(([^)\s]+)\)", page.read_text())]


def test_readme_opens_with_a_picture_and_stays_short():
    text = (REPO / "README.md").read_text()
    lines = text.splitlines()
    assert len(lines) <= 150
    first = next(i for i, ln in enumerate(lines) if ln.startswith("!["))
    assert first <= 3  # right under the title
    (image,) = _images(REPO / "README.md")
    assert image.is_file() and image.stat().st_size > 10_000


def test_notebooks_page_shows_each_notebooks_figure():
    images = _images(REPO / "docs" / "notebooks.md")
    for nb in figures.NOTEBOOKS:
        assert any(nb in p.name for p in images), nb
    for path in images:
        assert path.is_file() and path.stat().st_size > 5_000, path


def test_learning_milestones_from_a_results_summary():
    series, source, milestones = figures.learning_series(figures.DEFAULT_LEARNING)
    assert milestones and "H200" in source
    assert len(series) >= 3  # the push_cube variants of the diagnosis run
    for label, x, y in series:
        assert x[0] == 0 and y[0] == 0 and np.all(np.diff(x) >= 0), label
        assert np.all((y >= 0) & (y <= 1))
    resets = next(s for s in series if s[0] == figures.VARIANT_LABELS["resets"])
    assert resets[2][-1] == pytest.approx(0.955, abs=1e-3)  # README's push_cube row


def test_learning_curve_from_a_run_folder(tmp_path):
    from rzjax.metrics_log import RunLogger

    logger = RunLogger(str(tmp_path), "test")
    for step, s in ((0, 0.0), (100, 0.25), (200, 0.75)):
        logger.log(step, {"eval/success_once": s})
    logger.close()
    ((label, x, y),), _, milestones = figures.learning_series(str(tmp_path))
    assert not milestones
    np.testing.assert_array_equal(x, [0, 100, 200])
    np.testing.assert_array_equal(y, [0.0, 0.25, 0.75])
