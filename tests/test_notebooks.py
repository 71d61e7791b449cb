"""Execute every notebook at CI size (RZJAX_NOTEBOOK_SMALL=1) and check what it produced.

Each notebook runs in a fresh python3 kernel (nbclient) with a temporary working and output
directory; a cell error fails the test with the cell's traceback. The artefact checks make sure
a notebook did not silently skip its plots, tables or video.
"""

from __future__ import annotations

import importlib.util
import json
import os
import resource
import time
from pathlib import Path

import pytest

nbformat = pytest.importorskip("nbformat")
nbclient = pytest.importorskip("nbclient")

NB_DIR = Path(__file__).resolve().parents[1] / "notebooks"
CELL_TIMEOUT_S = 900  # per cell; the slowest cell compiles an MJX Panda rollout on a loaded CPU


def _builder():
    spec = importlib.util.spec_from_file_location("nb_build", NB_DIR / "_build.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def _children_cpu_s() -> float:
    ru = resource.getrusage(resource.RUSAGE_CHILDREN)
    return ru.ru_utime + ru.ru_stime


def _execute(name: str, tmp_path: Path, monkeypatch) -> tuple[nbformat.NotebookNode, Path]:
    out = tmp_path / "out"
    monkeypatch.setenv("RZJAX_NOTEBOOK_SMALL", "1")
    monkeypatch.setenv("RZJAX_NOTEBOOK_OUT", str(out))
    monkeypatch.setenv("MPLBACKEND", "module://matplotlib_inline.backend_inline")
    nb = nbformat.read(NB_DIR / name, as_version=4)
    client = nbclient.NotebookClient(
        nb, timeout=CELL_TIMEOUT_S, kernel_name="python3",
        resources={"metadata": {"path": str(tmp_path)}},
    )
    t0, cpu0 = time.perf_counter(), _children_cpu_s()
    client.execute()  # the kernel is a child process, reaped at shutdown: its CPU time counts
    print(f"{name}: executed in {time.perf_counter() - t0:.1f} s wall, "
          f"{_children_cpu_s() - cpu0:.1f} s kernel CPU")
    keep = os.environ.get("RZJAX_NOTEBOOK_SAVE_DIR")  # to look at the executed outputs
    if keep:
        Path(keep).mkdir(parents=True, exist_ok=True)
        nbformat.write(nb, Path(keep) / name)
    return nb, out


def _outputs(nb) -> list[dict]:
    return [o for c in nb.cells if c.cell_type == "code" for o in c.get("outputs", [])]


def _mime_count(nb, mime: str) -> int:
    return sum(mime in o.get("data", {}) for o in _outputs(nb))


def _text(nb) -> str:
    parts = []
    for o in _outputs(nb):
        if "text" in o:
            parts.append(o["text"])
        for mime in ("text/plain", "text/markdown"):
            if mime in o.get("data", {}):
                parts.append(o["data"][mime])
    return "\n".join(parts)


def _markdown_tables(nb) -> list[str]:
    out = []
    for o in _outputs(nb):
        md = o.get("data", {}).get("text/markdown", "")
        if "|---" in md.replace(" ", ""):
            out.append(md)
    return out


def test_stored_notebooks_are_stripped_and_match_the_generator():
    builder = _builder()
    assert sorted(builder.NOTEBOOKS) == sorted(p.name for p in NB_DIR.glob("*.ipynb"))
    for name in builder.NOTEBOOKS:
        stored = (NB_DIR / name).read_text()
        assert stored == builder.render(name), f"{name} is stale: run python notebooks/_build.py"
        nb = json.loads(stored)
        for cell in nb["cells"]:
            if cell["cell_type"] == "code":
                assert cell["outputs"] == [] and cell["execution_count"] is None, name
        first_code = next(c for c in nb["cells"] if c["cell_type"] == "code")
        assert 'os.environ.get("RZJAX_NOTEBOOK_SMALL", "0") == "1"' in "".join(first_code["source"])


@pytest.mark.slow
def test_01_quickstart(tmp_path, monkeypatch):
    nb, out = _execute("01_quickstart.ipynb", tmp_path, monkeypatch)
    assert _mime_count(nb, "image/png") >= 2  # the reset frame and the potential figure
    assert "RANDOM WEIGHTS" in _text(nb)
    assert (out / "01_quickstart" / "potential_along_episode.png").stat().st_size > 0
    import numpy as np

    ep = np.load(out / "01_quickstart" / "episode.npz")
    assert ep["phi"].shape == ep["progress"].shape == (51,)
    assert np.isfinite(ep["phi"]).all() and ep["r_zero"].shape == (50,)
    assert ep["progress"][-1] > 0.5  # the oracle pushed the cube into the target


@pytest.mark.slow
def test_02_completion_sense(tmp_path, monkeypatch):
    nb, out = _execute("02_completion_sense.ipynb", tmp_path, monkeypatch)
    d = out / "02_completion_sense"
    for f in ("report.md", "table.csv", "keyframes.png", "potential_vs_completion.png"):
        assert (d / f).stat().st_size > 0, f
    assert _mime_count(nb, "image/png") >= 3  # keyframes, potentials, seeded curves
    tables = _markdown_tables(nb)
    assert len(tables) >= 2 and any("FTA" in t for t in tables)
    assert "RANDOM WEIGHTS" in _text(nb) and "J+ " in _text(nb)


@pytest.mark.slow
def test_03_training(tmp_path, monkeypatch):
    nb, out = _execute("03_training.ipynb", tmp_path, monkeypatch)
    d = out / "03_training"
    for run in ("dense", "dense_zero"):
        final = json.loads((d / run / "final.json").read_text())
        assert final["steps"] > 0 and "success_once" in final
        assert (d / run / "metrics.csv").stat().st_size > 0
    assert (d / "compare.png").stat().st_size > 0 and (d / "dynamics.png").stat().st_size > 0
    assert (d / "trained_policy.gif").stat().st_size > 0
    assert _mime_count(nb, "image/png") >= 2 and _mime_count(nb, "image/gif") == 1
    assert any("success_once" in t for t in _markdown_tables(nb))


@pytest.mark.slow
def test_04_reward_in_your_brax_env(tmp_path, monkeypatch):
    nb, _ = _execute("04_reward_in_your_brax_env.ipynb", tmp_path, monkeypatch)
    tables = _markdown_tables(nb)
    assert any("reward/zero" in t and "potential" in t for t in tables)
    assert _mime_count(nb, "image/png") >= 1
    text = _text(nb)
    assert "RANDOM WEIGHTS" in text and "AutoResetWrapper" in text and "reward/zero" in text
