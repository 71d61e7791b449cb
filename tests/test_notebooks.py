"""The notebooks: stored clean, run the way users run them, and the helper they share.

Each notebook is executed at CI size (RZJAX_NOTEBOOK_SMALL=1) in a fresh python3 kernel
(nbclient) started as Jupyter starts one: the working directory is a temporary folder and
neither RZJAX_NOTEBOOK_OUT nor MPLBACKEND is set, so outputs go to the relative default
``notebook_outputs/`` and figures through the kernel's inline backend. A cell error fails the
test with the cell's traceback; the artefact checks make sure a notebook did not silently skip
its plots, tables or video.
"""

from __future__ import annotations

import dataclasses
import json
import os
import re
import resource
import time
from pathlib import Path

import pytest

from rzjax import notebook as rznb

nbformat = pytest.importorskip("nbformat")
nbclient = pytest.importorskip("nbclient")

NB_DIR = Path(__file__).resolve().parents[1] / "notebooks"
NOTEBOOKS = ("01_quickstart.ipynb", "02_completion_sense.ipynb", "03_training.ipynb",
             "04_reward_in_your_brax_env.ipynb")
CELL_TIMEOUT_S = 900  # per cell; the slowest cell compiles an MJX Panda rollout on a loaded CPU
# ![alt](target) and [text](target) links in markdown cells (targets without a scheme are files).
LINK = re.compile(r"!?\[[^\]]*\]\(([^)\s]+)\)")


# --- the stored notebooks ---------------------------------------------------------------------

def test_the_notebooks_are_the_source():
    assert sorted(p.name for p in NB_DIR.glob("*.ipynb")) == sorted(NOTEBOOKS)
    assert not (NB_DIR / "_build.py").exists()  # no generator: edit the .ipynb files


@pytest.mark.parametrize("name", NOTEBOOKS)
def test_stored_notebook_has_no_outputs(name):
    nb = nbformat.read(NB_DIR / name, as_version=4)
    nbformat.validate(nb)
    assert nb.metadata.kernelspec.name == "python3"
    assert "widgets" not in nb.metadata  # widget state is an output too
    for i, cell in enumerate(nb.cells):
        if cell.cell_type == "code":
            assert cell.outputs == [], f"{name} cell {i}: clear its outputs before committing"
            assert cell.execution_count is None, f"{name} cell {i}: has an execution count"
        assert "attachments" not in cell, f"{name} cell {i}: link images instead of attaching"


@pytest.mark.parametrize("name", NOTEBOOKS)
def test_notebook_uses_the_shared_size_switch(name):
    nb = nbformat.read(NB_DIR / name, as_version=4)
    first_code = next(c for c in nb.cells if c.cell_type == "code")
    assert "SMALL = small_mode()" in first_code.source
    code = "\n".join(c.source for c in nb.cells if c.cell_type == "code")
    # Outputs and CLIP come from rzjax.notebook only, so every notebook behaves the same way.
    assert "os.environ" not in code and "tiny_random" not in code


@pytest.mark.parametrize("name", NOTEBOOKS)
def test_markdown_links_to_files_resolve(name):
    nb = nbformat.read(NB_DIR / name, as_version=4)
    for cell in nb.cells:
        if cell.cell_type != "markdown":
            continue
        for target in LINK.findall(cell.source):
            if "://" in target or target.startswith("#"):
                continue
            assert (NB_DIR / target.split("#")[0]).exists(), f"{name}: broken link {target}"


# --- the helper -------------------------------------------------------------------------------

def test_small_mode_reads_the_environment(monkeypatch):
    monkeypatch.delenv("CI", raising=False)
    monkeypatch.delenv(rznb.SMALL_ENV, raising=False)
    assert not rznb.small_mode()
    monkeypatch.setenv(rznb.SMALL_ENV, "1")
    assert rznb.small_mode()
    monkeypatch.setenv(rznb.SMALL_ENV, "0")
    assert not rznb.small_mode()
    for value, small in (("true", True), ("1", True), ("", False), ("false", False)):
        monkeypatch.setenv("CI", value)
        assert rznb.small_mode() is small, value


def test_output_dir_is_absolute_and_created(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    monkeypatch.delenv(rznb.OUT_ENV, raising=False)
    out = rznb.output_dir("01_quickstart")
    assert out.is_absolute() and out.is_dir()
    assert out == tmp_path.resolve() / rznb.DEFAULT_OUT / "01_quickstart"
    monkeypatch.setenv(rznb.OUT_ENV, "rel/out")  # a relative override is resolved too
    assert rznb.output_dir("x") == tmp_path.resolve() / "rel" / "out" / "x"
    monkeypatch.setenv(rznb.OUT_ENV, str(tmp_path / "abs"))
    assert rznb.output_dir("x") == tmp_path / "abs" / "x"


def test_load_clip_labels_the_random_fixture(monkeypatch, capsys):
    from rzjax import clip as rzclip

    model = rznb.load_clip(small=True)
    assert model.config.random_fixture
    assert "RANDOM WEIGHTS" in capsys.readouterr().out  # outside IPython the warning is printed

    fixture = rzclip.load

    def unavailable(name):  # no real weights; the fixture needs none
        if name == rzclip.RANDOM_FIXTURE:
            return fixture(name)
        raise rzclip.WeightsUnavailableError(f"no weights for {name}: run X elsewhere")

    monkeypatch.setattr(rzclip, "load", unavailable)
    model = rznb.load_clip(small=False)
    out = capsys.readouterr().out
    assert model.config.random_fixture
    assert "no weights for ViT-B-32: run X elsewhere" in out and "RANDOM WEIGHTS" in out

    real = model._replace(config=dataclasses.replace(model.config, random_fixture=False))
    monkeypatch.setattr(rzclip, "load", lambda name: real)
    assert rznb.load_clip(small=False) is real
    out = capsys.readouterr().out
    assert out.startswith("reward model: CLIP") and "RANDOM" not in out


def test_random_weights_warning_names_the_fixture():
    text = rznb.random_weights_warning("tiny-random [tiny]")
    assert "tiny-random [tiny]" in text and "RANDOM WEIGHTS" in text and "not CLIP" in text


# --- executing the notebooks ------------------------------------------------------------------

def _children_cpu_s() -> float:
    ru = resource.getrusage(resource.RUSAGE_CHILDREN)
    return ru.ru_utime + ru.ru_stime


def _execute(name: str, tmp_path: Path, monkeypatch) -> tuple[nbformat.NotebookNode, Path]:
    """Run a notebook as Jupyter would from ``tmp_path``; returns it and its output folder."""
    monkeypatch.setenv(rznb.SMALL_ENV, "1")
    # Users set neither: the notebook must work with the relative default output folder and
    # the backend ipykernel picks (inline).
    monkeypatch.delenv(rznb.OUT_ENV, raising=False)
    monkeypatch.delenv("MPLBACKEND", raising=False)
    work = tmp_path / "work"
    work.mkdir()
    nb = nbformat.read(NB_DIR / name, as_version=4)
    client = nbclient.NotebookClient(
        nb, timeout=CELL_TIMEOUT_S, kernel_name="python3",
        resources={"metadata": {"path": str(work)}},  # the kernel's working directory
    )
    t0, cpu0 = time.perf_counter(), _children_cpu_s()
    client.execute()  # the kernel is a child process, reaped at shutdown: its CPU time counts
    print(f"{name}: executed in {time.perf_counter() - t0:.1f} s wall, "
          f"{_children_cpu_s() - cpu0:.1f} s kernel CPU")
    keep = os.environ.get("RZJAX_NOTEBOOK_SAVE_DIR")  # to look at the executed outputs
    if keep:
        Path(keep).mkdir(parents=True, exist_ok=True)
        nbformat.write(nb, Path(keep) / name)
    return nb, work / rznb.DEFAULT_OUT / Path(name).stem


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


@pytest.mark.slow
def test_01_quickstart(tmp_path, monkeypatch):
    nb, out = _execute("01_quickstart.ipynb", tmp_path, monkeypatch)
    assert _mime_count(nb, "image/png") >= 2  # the reset frame and the potential figure
    assert "RANDOM WEIGHTS" in _text(nb)
    assert (out / "potential_along_episode.png").stat().st_size > 0
    import numpy as np

    ep = np.load(out / "episode.npz")
    assert ep["phi"].shape == ep["progress"].shape == (51,)
    assert np.isfinite(ep["phi"]).all() and ep["r_zero"].shape == (50,)
    assert ep["progress"][-1] > 0.5  # the oracle pushed the cube into the target


@pytest.mark.slow
def test_02_completion_sense(tmp_path, monkeypatch):
    nb, out = _execute("02_completion_sense.ipynb", tmp_path, monkeypatch)
    for f in ("report.md", "table.csv", "keyframes.png", "potential_vs_completion.png"):
        assert (out / f).stat().st_size > 0, f
    assert _mime_count(nb, "image/png") >= 2  # keyframes, potentials (SMALL: no seeded run)
    tables = _markdown_tables(nb)
    assert len(tables) >= 2 and any("FTA" in t for t in tables)
    assert "RANDOM WEIGHTS" in _text(nb) and "J+ " in _text(nb)


@pytest.mark.slow
def test_03_training(tmp_path, monkeypatch):
    nb, out = _execute("03_training.ipynb", tmp_path, monkeypatch)
    for run in ("dense", "dense_zero"):
        final = json.loads((out / run / "final.json").read_text())
        assert final["steps"] > 0 and "success_once" in final
        assert (out / run / "metrics.csv").stat().st_size > 0
        ckpts = [p for p in (out / run / "checkpoints").iterdir() if p.name.isdigit()]
        assert ckpts, run  # checkpoints under the relative default folder (issue 20)
    meta = json.loads((out / "dense_zero" / "metadata.json").read_text())
    assert meta["reward"] == "dense+zero" and "RANDOM WEIGHTS" in meta["reward_model"]
    assert (out / "compare.png").stat().st_size > 0 and (out / "dynamics.png").stat().st_size > 0
    assert (out / "trained_policy.gif").stat().st_size > 0
    assert _mime_count(nb, "image/png") >= 2 and _mime_count(nb, "image/gif") == 1
    assert any("success_once" in t for t in _markdown_tables(nb))
    text = _text(nb)
    assert "RANDOM WEIGHTS" in text
    gap = re.search(r"largest action difference to result.params: (\S+)", text)
    assert gap and float(gap.group(1)) < 1e-5  # the reloaded checkpoint is the final policy


@pytest.mark.slow
def test_04_reward_in_your_brax_env(tmp_path, monkeypatch):
    nb, _ = _execute("04_reward_in_your_brax_env.ipynb", tmp_path, monkeypatch)
    tables = _markdown_tables(nb)
    assert any("reward/zero" in t and "potential" in t for t in tables)
    assert _mime_count(nb, "image/png") >= 1
    text = _text(nb)
    assert "RANDOM WEIGHTS" in text and "reward/zero" in text
    found = re.findall(r"(training|evaluation) env: (.+)\n\s+metrics: (.+)", text)
    stacks = {name: (chain, metrics) for name, chain, metrics in found}
    train_chain, train_metrics = stacks["training"]
    eval_chain, eval_metrics = stacks["evaluation"]
    assert "RewardZeroEnv" in train_chain and "AnyStateAutoReset" in train_chain
    assert "reward/zero" in train_metrics
    # ppo_kwargs leaves Brax's eval env unshaped: no Reward-Zero wrapper, no CLIP, env reward
    assert "RewardZeroEnv" not in eval_chain and "reward/zero" not in eval_metrics
