"""Completion-sense mini benchmark (Reward-Zero §4.1): the command line on ``rzjax.completion``.

python bench/completion_sense.py --quick                  # CPU pipeline check, tiny-random
python bench/completion_sense.py --clip ViT-B-32          # real converted CLIP weights
python bench/completion_sense.py --regenerate-episodes    # roll out and rewrite the stored file
python bench/completion_sense.py --check-episodes         # roll out, compare; exit 1 if changed

A bad flag ends with one line on stderr naming the problem and the fix and exit code 2, a
missing input with one line and exit code 1 (``rzjax.cli``); ``--debug`` (or ``RZJAX_DEBUG=1``)
shows the traceback instead.
"""

from __future__ import annotations

import argparse
import dataclasses
import importlib
import math
import sys
import time
from collections.abc import Mapping, Sequence
from pathlib import Path

from rzjax import caches, validate
from rzjax.cli import OneLineParser, run_main
from rzjax.completion import BenchConfig, episodes, rollout, run_benchmark
from rzjax.completion.paper import TASK_ORDER
from rzjax.completion.report import write_figures, write_tables
from rzjax.errors import UsageError, UserError

PROG = "completion_sense"
RANDOM_FIXTURE = "tiny-random"


def build_parser() -> argparse.ArgumentParser:
    """The benchmark's argument parser."""
    from rzjax.reward.config import RewardZeroConfig  # here: rzjax.reward imports brax
    p = OneLineParser(
        prog=PROG,
        description="Reward-Zero completion-sense mini benchmark (paper §4.1) on rzjax MJX tasks.",
    )
    p.add_argument(
        "--clip",
        default=None,
        help=f"CLIP model (ViT-B-32 default; {RANDOM_FIXTURE} = random-weight test fixture)",
    )
    p.add_argument("--clip-cache-dir", default=None, help="where converted CLIP weights live")
    p.add_argument("--clip-dtype", default="float32", choices=("float32", "bfloat16", "auto"),
                   help="CLIP compute dtype (auto: bfloat16 on GPU)")
    p.add_argument("--tasks", nargs="+", default=list(TASK_ORDER),
                   help="task names, space- or comma-separated")
    p.add_argument(
        "--skip-missing-tasks",
        action="store_true",
        help="drop tasks that fail to load or whose oracle never succeeds (named in the report)",
    )
    p.add_argument(
        "--live-episodes",
        action="store_true",
        help="roll the paper episodes out in MJX instead of rendering their stored keyframe "
        "states (minutes of compile on a CPU)",
    )
    p.add_argument(
        "--num-seeds",
        type=int,
        default=None,
        help="run the seeded variant with N episodes per task (>= 2; rolled out live, slow on a "
        "CPU); without it only the paper table and its distractor control run",
    )
    p.add_argument("--stages", type=int, default=11, help="seeded variant: completion stages")
    p.add_argument("--no-seeded", action="store_true", help="skip the seeded variant")
    p.add_argument("--no-distractor", action="store_true", help="skip the distractor variant")
    p.add_argument("--alphas", default="1.0,0.9,0.7,0.5", help="CLIP-direct alphas in [0, 1]")
    p.add_argument("--vlmrm-alpha", type=float, default=0.5)
    p.add_argument("--tau", type=float, default=None,
                   help="completion-bonus threshold the report evaluates (default: training's, "
                        f"{RewardZeroConfig.tau:g})")
    p.add_argument("--k", type=float, default=None,
                   help="completion-bonus steepness the report evaluates (default: training's, "
                        f"{RewardZeroConfig.k:g})")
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
    p.add_argument("--first-seed", type=int, default=0, help="first seed of live rollouts")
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
    p.add_argument("--bootstrap", type=int, default=None, help="bootstrap resamples (>= 100; 2000)")
    p.add_argument("--out", default="results/completion_sense", help="output folder")
    p.add_argument(
        "--quick",
        action="store_true",
        help=f"tiny CPU check: {RANDOM_FIXTURE} CLIP unless --clip is given, 200 bootstrap "
        "resamples, 3 latency repeats",
    )
    cache = p.add_mutually_exclusive_group()
    cache.add_argument(
        "--compilation-cache",
        default=None,
        metavar="DIR",
        help="JAX persistent compilation cache: reruns skip the renderer's and CLIP's XLA "
        "compile, most of a CPU run (default $JAX_COMPILATION_CACHE_DIR, else none)",
    )
    cache.add_argument(
        "--no-compilation-cache", action="store_true",
        help="compile everything afresh, even with $JAX_COMPILATION_CACHE_DIR set",
    )
    stored = p.add_argument_group(
        "stored paper episodes", "instead of the benchmark: roll the paper episodes of --tasks "
        "out live (minutes of MJX compile per task on a CPU) and")
    mode = stored.add_mutually_exclusive_group()
    mode.add_argument("--regenerate-episodes", action="store_true",
                      help="write their keyframe states into the stored file")
    mode.add_argument("--check-episodes", action="store_true",
                      help="compare them with the stored file, write nothing; exit 1 if changed")
    stored.add_argument("--episodes-file", type=Path, default=None,
                        help="the stored file (default: the one shipped with rzjax)")
    return p


def _import(flag: str, spec: str):
    if ":" not in spec:
        raise UsageError(f"{flag} expects MODULE:FUNCTION, got {spec!r}")
    mod, fn = spec.split(":", 1)
    try:
        return getattr(importlib.import_module(mod), fn)
    except (ImportError, AttributeError) as e:
        raise UsageError(f"{flag} {spec!r} cannot be imported ({e}); check the module path") from e


def _alphas(flag: str, text: str) -> tuple[float, ...]:
    """Comma-separated weights in [0, 1], each once."""
    example = "e.g. --alphas 1.0,0.9,0.7,0.5"
    out = []
    for item in (x.strip() for x in text.split(",")):
        try:
            a = float(item)
        except ValueError:
            raise UsageError(f"{flag} {text!r}: {item!r} is not a number; {example}") from None
        if not (math.isfinite(a) and 0.0 <= a <= 1.0):
            raise UsageError(f"{flag} {text!r}: {item} is outside [0, 1]; {example}")
        if a in out:
            raise UsageError(f"{flag} {text!r}: {item} is given twice; list each alpha once")
        out.append(a)
    return tuple(out)


def _clip_name(a: argparse.Namespace) -> str:
    """The model to load, checked against the names rzjax.clip knows (no loading yet)."""
    from rzjax.clip import model_names

    name = a.clip or (RANDOM_FIXTURE if a.quick else "ViT-B-32")
    valid = model_names()
    if name not in valid:
        raise UsageError(f"--clip {name!r} is not a known model; use one of {', '.join(valid)}")
    return name


def task_names(items) -> list[str]:
    """``--tasks`` values, space- or comma-separated (as every rzjax command takes them)."""
    return [t.strip() for item in items for t in item.split(",") if t.strip()]


def _validate(a: argparse.Namespace) -> dict:
    """Every flag checked up front (before any model or task loads) -> BenchConfig fields."""
    import rzjax.tasks as tasks
    from rzjax.tasks.base import MjxTask

    valid = tasks.names(MjxTask)  # the tasks with oracles (not the point_mass toy)

    if a.num_seeds is not None and a.num_seeds < 2:
        raise UsageError(
            f"--num-seeds {a.num_seeds}: the seeded variant needs at least 2 episodes per task; "
            "pass --num-seeds 2 or more, or leave it out for the paper table only"
        )
    if a.bootstrap is not None and a.bootstrap < 100:
        raise UsageError(
            f"--bootstrap {a.bootstrap}: a 95 % CI needs at least 100 resamples; pass "
            "--bootstrap 100 or more (default 2000)"
        )
    if a.stages < 2:
        raise UsageError(f"--stages {a.stages}: need at least 2 (0 % and 100 %); default 11")
    if not (math.isfinite(a.vlmrm_alpha) and 0.0 <= a.vlmrm_alpha <= 1.0):
        raise UsageError(f"--vlmrm-alpha {a.vlmrm_alpha}: must be in [0, 1] (default 0.5)")
    if a.tau is not None and not math.isfinite(a.tau):
        raise UsageError(f"--tau {a.tau}: must be a finite number")
    if a.k is not None and not (math.isfinite(a.k) and a.k > 0):
        raise UsageError(f"--k {a.k}: must be a finite number > 0")
    for flag, v in (("--max-attempts", a.max_attempts), ("--rollout-batch", a.rollout_batch)):
        if v is not None and v < 1:
            raise UsageError(f"{flag} {v}: must be at least 1 (or left out for the default)")
    if a.first_seed < 0:
        raise UsageError(f"--first-seed {a.first_seed}: seeds are >= 0")
    if a.first_seed != 0 and not a.live_episodes:
        raise UsageError(
            f"--first-seed {a.first_seed}: the stored paper episodes start at seed 0; add "
            "--live-episodes to roll them out from another seed"
        )
    for flag, folder in (("--out", a.out), ("--compilation-cache", a.compilation_cache)):
        if folder:
            try:
                validate.writable_folder(folder, flag)
            except validate.ConfigError as e:
                raise UsageError(str(e)) from None
    names = task_names(a.tasks)
    unknown = [t for t in names if t not in valid]
    if unknown or not names:
        raise UsageError(f"--tasks: unknown {unknown or 'empty'}; valid: {','.join(TASK_ORDER)}")
    baselines = []
    for item in a.baseline_prompt:
        if "=" not in item:
            raise UsageError(f"--baseline-prompt expects TASK=SENTENCE, got {item!r}")
        t, s = (x.strip() for x in item.split("=", 1))
        if t not in names:
            known = "not a task" if t not in valid else "not among --tasks"
            raise UsageError(f"--baseline-prompt {item!r}: {t!r} is {known}; give TASK=SENTENCE "
                             f"for one of {','.join(names)}")
        if not validate.is_sentence(s):
            raise UsageError(f"--baseline-prompt {item!r}: the sentence is empty; give "
                             "TASK=SENTENCE with a non-empty sentence")
        baselines.append((t, s))
    run_seeded = a.num_seeds is not None and not a.no_seeded
    return dict(
        tasks=tuple(dict.fromkeys(names)),
        **({"seeds": a.num_seeds} if a.num_seeds is not None else {}),
        **({"tau": a.tau} if a.tau is not None else {}),
        **({"k": a.k} if a.k is not None else {}),
        n_seeded_stages=a.stages,
        run_seeded=run_seeded,
        alphas=_alphas("--alphas", a.alphas),
        vlmrm_alpha=a.vlmrm_alpha,
        n_boot=a.bootstrap if a.bootstrap is not None else (200 if a.quick else 2000),
        latency_repeats=3 if a.quick else 20,
        first_seed=a.first_seed,
        rollout_batch=a.rollout_batch,
        skip_failed_tasks=a.skip_missing_tasks,
        max_attempts=a.max_attempts,
        baselines=tuple(baselines),
        paper_episodes="rollout" if a.live_episodes else "stored",
    )


def load_embedder(name: str, cache_dir: str | None = None, dtype: str = "float32"):
    """A ``ClipEmbedder`` for ``name`` ('tiny-random' = the random-weight fixture)."""
    from rzjax import clip as rzclip
    from rzjax.reward.embedder import ClipEmbedder, resolve_dtype

    try:
        loaded = rzclip.load(name, cache_dir=cache_dir)
    except (rzclip.WeightsUnavailableError, FileNotFoundError, OSError) as e:
        raise UsageError(
            f"--clip {name}: converted weights are not available: {' '.join(str(e).split())}"
            f" (--clip-cache-dir points elsewhere; --clip {RANDOM_FIXTURE} checks the "
            "pipeline without weights)"
        ) from e
    return ClipEmbedder(loaded, resolve_dtype(dtype))


def _available_tasks(names: Sequence[str], skip: bool, height: int, width: int):
    """Load each task once (cached for the run); drop failing ones only with ``skip``."""
    handles, missing = {}, {}
    for t in names:
        try:
            handles[t] = episodes.default_task_loader(t, height, width)
        except Exception as e:  # noqa: BLE001 - reported, and fatal unless --skip-missing-tasks
            if not skip:
                raise UsageError(
                    f"task {t!r} is not usable ({type(e).__name__}: {e}); drop it from --tasks "
                    "or pass --skip-missing-tasks"
                ) from e
            missing[t] = f"{type(e).__name__}: {e}"
    return handles, missing


def compilation_cache_dir(a: argparse.Namespace, env: Mapping[str, str]) -> str | None:
    """Where the run keeps compiled XLA programs (None: nowhere), as every rzjax command line
    decides it (``rzjax.caches``: off unless asked). On a CPU the paper table's time is almost
    all the renderer's compile (one per task scene), which a cached rerun skips."""
    return caches.compilation_cache_dir(a.compilation_cache, env,
                                        enabled=not a.no_compilation_cache)


def _run(a: argparse.Namespace) -> int:
    fields = _validate(a)  # before any model or task loads: a bad flag answers at once
    clip_name = _clip_name(a)
    caches.configure_compilation_cache(a.compilation_cache, enabled=not a.no_compilation_cache)
    captioner = _import("--captioner", a.captioner) if a.captioner else None
    text_embed = _import("--text-embedder", a.text_embedder) if a.text_embedder else None
    t0 = time.perf_counter()
    embedder = load_embedder(clip_name, a.clip_cache_dir, a.clip_dtype)  # fails fast if no weights
    print(f"[{PROG}] image/text model: {embedder.name}")
    handles, missing = _available_tasks(fields["tasks"], a.skip_missing_tasks, 224, 224)
    if not handles:
        raise UsageError(f"no usable task among {list(fields['tasks'])}: {missing}")
    for t, why in missing.items():
        print(f"[{PROG}] skipping task {t}: {why}", file=sys.stderr)
    fields.update(tasks=tuple(handles), run_distractor=not a.no_distractor and len(handles) >= 2)
    out = Path(a.out)
    res = run_benchmark(
        BenchConfig(**fields),
        embedder,
        out_dir=out,
        loader=lambda name, h, w: handles[name],
        captioner=captioner,
        captioner_name=a.captioner,
        text_embed=text_embed,
        log=lambda s: print(f"[{PROG}] {s}"),
    )
    res = dataclasses.replace(res, missing_tasks={**missing, **res.missing_tasks})
    paths = {**write_tables(res, out), **write_figures(res, out)}
    print(paths["md"].read_text())
    print(
        f"[{PROG}] wrote {', '.join(str(p) for p in paths.values())} "
        f"in {time.perf_counter() - t0:.1f}s"
    )
    return 0


def _stored_episodes(a: argparse.Namespace) -> int:
    """``--regenerate-episodes`` / ``--check-episodes`` (exit 1 if the states changed)."""
    tasks = task_names(a.tasks)
    unknown = sorted(set(tasks) - set(TASK_ORDER))
    if unknown:
        raise UsageError(f"--tasks: {unknown} are not paper tasks; valid: {','.join(TASK_ORDER)}")
    path = Path(a.episodes_file or episodes.default_store_path())
    try:
        entries = rollout.regenerate(path, tasks, write=a.regenerate_episodes,
                                     log=lambda s: print(s, flush=True))
    except OSError as e:  # e.g. a read-only install: one line (--episodes-file writes elsewhere)
        raise UserError(f"{path}: {e}") from e
    changed = [n for n, e in entries.items() if episodes.compare(path, n, e) != episodes.UNCHANGED]
    return 1 if a.check_episodes and changed else 0


def main(argv: Sequence[str] | None = None) -> int:
    """Run the benchmark, write tables and figures under --out, print the markdown report (or
    regenerate / check the stored paper episodes)."""
    return run_main(_main, argv, prog=PROG, errors=(UserError,))


def _main(argv: Sequence[str] | None) -> int:
    a = build_parser().parse_args(argv)
    try:
        if a.regenerate_episodes or a.check_episodes:
            return _stored_episodes(a)
        return _run(a)
    except (episodes.MissingEpisodesError, episodes.StaleEpisodesError) as e:
        # The stored states cannot serve: live rollouts can (the hint follows the type).
        raise UserError(f"{' '.join(str(e).split())} (or pass --live-episodes)") from e
    except rollout.NoSuccessError as e:  # the message is the whole story: one line
        raise UserError(" ".join(str(e).split())) from e


if __name__ == "__main__":
    sys.exit(main())
