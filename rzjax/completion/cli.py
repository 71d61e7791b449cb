"""Command line of the completion-sense benchmark (``bench/completion_sense.py`` calls ``main``)."""

from __future__ import annotations

import argparse
import importlib
import sys
import time
from collections.abc import Sequence
from pathlib import Path

from rzjax.completion.score import TASK_ORDER

__all__ = ["build_parser", "load_embedder", "main"]

FETCH_HINT = (
    "Converted CLIP weights for {name!r} are not available:\n{err}\n"
    "(rzjax.clip.load caches converted weights under $RZJAX_CACHE_DIR/clip or ~/.cache/rzjax/clip;"
    " --clip-cache-dir points elsewhere.) For a pipeline check without weights use "
    "--clip tiny-random."
)


def build_parser() -> argparse.ArgumentParser:
    """The benchmark's argument parser."""
    p = argparse.ArgumentParser(
        prog="completion_sense",
        description="Reward-Zero completion-sense mini benchmark (paper §4.1) on rzjax MJX tasks.",
    )
    p.add_argument(
        "--clip",
        default=None,
        help="CLIP model (ViT-B-32 default; tiny-random = random-weight test fixture)",
    )
    p.add_argument("--clip-cache-dir", default=None, help="where converted CLIP weights live")
    p.add_argument("--dtype", default="float32", choices=("float32", "bfloat16", "auto"))
    p.add_argument("--tasks", default=",".join(TASK_ORDER), help="comma-separated task names")
    p.add_argument(
        "--skip-missing-tasks",
        action="store_true",
        help="drop tasks that fail to load or whose oracle never succeeds (named in the report)",
    )
    p.add_argument("--seeds", type=int, default=None, help="seeded variant: episodes per task (20)")
    p.add_argument("--stages", type=int, default=11, help="seeded variant: completion stages")
    p.add_argument("--no-seeded", action="store_true", help="skip the seeded variant")
    p.add_argument("--no-distractor", action="store_true", help="skip the distractor variant")
    p.add_argument("--alphas", default="1.0,0.9,0.7,0.5", help="CLIP-direct alphas")
    p.add_argument("--vlmrm-alpha", type=float, default=0.5)
    p.add_argument(
        "--baseline-prompt",
        action="append",
        default=[],
        metavar="TASK=SENTENCE",
        help="override a VLM-RM baseline prompt (repeatable)",
    )
    p.add_argument(
        "--captioner",
        default=None,
        metavar="MODULE:FUNCTION",
        help="frames uint8[N,H,W,3] -> list[str]; enables the caption potential",
    )
    p.add_argument(
        "--text-embedder",
        default=None,
        metavar="MODULE:FUNCTION",
        help="list[str] -> float[N,D] for captions and goals (default: CLIP text tower)",
    )
    p.add_argument("--first-seed", type=int, default=0)
    p.add_argument(
        "--max-attempts",
        type=int,
        default=None,
        help="seeds tried per task before giving up (default 2x needed, at least needed + 2)",
    )
    p.add_argument(
        "--rollout-batch",
        type=int,
        default=None,
        help="seeds per vmapped rollout (default: all seeds of a task at once)",
    )
    p.add_argument("--bootstrap", type=int, default=None, help="bootstrap resamples (2000)")
    p.add_argument("--out", default="results/completion_sense", help="output folder")
    p.add_argument(
        "--quick",
        action="store_true",
        help="tiny CPU check: 3 seeds, 200 bootstrap resamples, tiny-random CLIP unless "
        "--clip is given",
    )
    return p


def _import(spec: str):
    if ":" not in spec:
        raise SystemExit(f"expected MODULE:FUNCTION, got {spec!r}")
    mod, fn = spec.split(":", 1)
    try:
        return getattr(importlib.import_module(mod), fn)
    except (ImportError, AttributeError) as e:
        raise SystemExit(f"cannot import {spec!r}: {e}") from e


def load_embedder(name: str, cache_dir: str | None = None, dtype: str = "float32"):
    """A ``ClipEmbedder`` for ``name`` ('tiny-random' = the random-weight fixture)."""
    from rzjax import clip as rzclip
    from rzjax.reward.embedder import ClipEmbedder, resolve_dtype

    if name == "tiny-random":
        loaded = rzclip.tiny_random(seed=0)
    else:
        try:
            loaded = rzclip.load(name, cache_dir=cache_dir)
        except (rzclip.WeightsUnavailableError, FileNotFoundError, OSError) as e:
            raise SystemExit(FETCH_HINT.format(name=name, err=e)) from e
    return ClipEmbedder(loaded, resolve_dtype(dtype))


def _available_tasks(names: Sequence[str], skip: bool, height: int, width: int):
    """Load each task once (cached for the run); drop failing ones only with ``skip``."""
    from rzjax.completion.episodes import default_task_loader

    handles, missing = {}, {}
    for t in names:
        try:
            handles[t] = default_task_loader(t, height, width)
        except Exception as e:  # noqa: BLE001 - reported, and fatal unless --skip-missing-tasks
            if not skip:
                raise SystemExit(f"task {t!r} is not usable: {type(e).__name__}: {e}") from e
            missing[t] = f"{type(e).__name__}: {e}"
    return handles, missing


def main(argv: Sequence[str] | None = None) -> int:
    """Run the benchmark, write tables and figures under --out, print the markdown report."""
    from rzjax.completion.figures import write_figures
    from rzjax.completion.runner import BenchConfig, run_benchmark
    from rzjax.completion.tables import write_tables

    a = build_parser().parse_args(argv)
    clip_name = a.clip or ("tiny-random" if a.quick else "ViT-B-32")
    seeds = a.seeds if a.seeds is not None else (3 if a.quick else 20)
    n_boot = a.bootstrap if a.bootstrap is not None else (200 if a.quick else 2000)
    baselines = []
    for item in a.baseline_prompt:
        if "=" not in item:
            raise SystemExit(f"--baseline-prompt expects TASK=SENTENCE, got {item!r}")
        t, s = item.split("=", 1)
        baselines.append((t.strip(), s.strip()))
    tasks = [t.strip() for t in a.tasks.split(",") if t.strip()]
    t0 = time.perf_counter()
    embedder = load_embedder(clip_name, a.clip_cache_dir, a.dtype)  # fail fast on missing weights
    print(f"[completion_sense] image/text model: {embedder.name}")
    handles, missing = _available_tasks(tasks, a.skip_missing_tasks, 224, 224)
    if not handles:
        raise SystemExit(f"no usable task among {tasks}: {missing}")
    for t, why in missing.items():
        print(f"[completion_sense] skipping task {t}: {why}", file=sys.stderr)
    config = BenchConfig(
        tasks=tuple(handles),
        seeds=seeds,
        n_seeded_stages=a.stages,
        run_seeded=not a.no_seeded,
        run_distractor=not a.no_distractor and len(handles) >= 2,
        alphas=tuple(float(x) for x in a.alphas.split(",")),
        vlmrm_alpha=a.vlmrm_alpha,
        n_boot=n_boot,
        latency_repeats=3 if a.quick else 20,
        first_seed=a.first_seed,
        rollout_batch=a.rollout_batch,
        skip_failed_tasks=a.skip_missing_tasks,
        max_attempts=a.max_attempts,
        baselines=tuple(baselines),
    )
    captioner = _import(a.captioner) if a.captioner else None
    text_embed = _import(a.text_embedder) if a.text_embedder else None
    out = Path(a.out)
    res = run_benchmark(
        config,
        embedder,
        out_dir=out,
        loader=lambda name, h, w: handles[name],
        captioner=captioner,
        captioner_name=a.captioner,
        text_embed=text_embed,
        log=lambda s: print(f"[completion_sense] {s}"),
    )
    res.missing_tasks = {**missing, **res.missing_tasks}
    paths = {**write_tables(res, out), **write_figures(res, out)}
    print(paths["md"].read_text())
    print(
        f"[completion_sense] wrote {', '.join(str(p) for p in paths.values())} "
        f"in {time.perf_counter() - t0:.1f}s"
    )
    return 0
