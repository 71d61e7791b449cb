"""`load()`: converted CLIP weights from the local cache, else download + convert (host side)."""

from __future__ import annotations

import os
import shutil
import tempfile
import warnings
from typing import NamedTuple

import jax
import jax.numpy as jnp

from rzjax import caches
from rzjax.clip.config import DEFAULT_MODEL, RANDOM_FIXTURE, CLIPConfig, model
from rzjax.clip.io import WEIGHT_FILES, MissingTokenizerWarning, is_converted, load_converted
from rzjax.clip.tokenizer import Tokenizer, find_bpe_gz
from rzjax.errors import UserError


class LoadedCLIP(NamedTuple):
    """What `load` returns."""

    params: dict
    config: CLIPConfig
    tokenizer: Tokenizer


class WeightsUnavailableError(UserError, RuntimeError):
    """Weights are neither cached nor downloadable; the message says what to run where.

    ``model``, ``target`` (the cache folder the converted weights belong in), ``repo_id`` and
    ``reason`` let a command line word the fix with its own flags.
    """

    def __init__(self, message: str, *, model: str = "", target: str = "",
                 repo_id: str = "", reason: str = ""):
        super().__init__(message)
        self.model, self.target, self.repo_id, self.reason = model, target, repo_id, reason


def cache_root(cache_dir: str | None = None) -> str:
    """cache_dir, else $RZJAX_CACHE_DIR/clip, else ~/.cache/rzjax/clip (read at call time)."""
    return cache_dir or caches.cache_root("clip")


def cache_key(name: str, repo_id: str, filename: str, revision: str | None) -> str:
    """Folder name of one converted source inside the cache."""
    stem = filename.rsplit(".", 1)[0]
    rev = (revision or "main").replace("/", "_")
    return f"{name}--{repo_id.replace('/', '--')}--{rev}--{stem}"


def _to_device(tree):
    return jax.tree_util.tree_map(jnp.asarray, tree)


def load_dir(directory: str) -> LoadedCLIP:
    """LoadedCLIP from a converted folder (tokenizer from its files, else the bundled vocab)."""
    params, config, _ = load_converted(directory)
    return LoadedCLIP(_to_device(params), config,
                      Tokenizer.from_dir(directory, config.context_length))


def load(name: str = DEFAULT_MODEL, *, cache_dir: str | None = None, repo_id: str | None = None,
         filename: str | None = None, revision: str | None = None) -> LoadedCLIP:
    """(params, config, tokenizer) for a CLIP model: cached conversion, else download + convert.

    ``name`` is one of ``rzjax.clip.model_names()``; "tiny-random" is the labelled random-weight
    fixture (``tiny_random(0)``, no download). ``repo_id`` replaces the model's hub repo.
    """
    config, source = model(name)
    if source is None:
        return tiny_random(0)
    repo_id = repo_id or source
    filename = filename or WEIGHT_FILES[0]
    target = os.path.join(cache_root(cache_dir), cache_key(name, repo_id, filename, revision))
    if is_converted(target):
        return load_dir(target)
    from rzjax.clip.conversion import convert, download

    try:
        path = download(repo_id, filename, revision)
    except Exception as e:
        reason = getattr(e, "reason", None) or f"{type(e).__name__}: {e}"
        rev = f" --revision {revision}" if revision else ""
        folder = os.path.basename(target)
        raise WeightsUnavailableError(
            f"CLIP {name}: not converted in {target} and not downloadable from "
            f"huggingface.co/{repo_id} ({reason}).\n"
            f"On a machine with network access run `python -m rzjax.clip.convert hf://{repo_id} "
            f"--filename {filename}{rev} --name {name} --out {folder}` and copy that folder to "
            f"the path above on this machine (docs/clip.md); without weights, "
            f'rzjax.clip.load("tiny-random") (random weights) or '
            f'RewardZeroConfig(potential="oracle") need no download.',
            model=name, target=target, repo_id=repo_id, reason=reason) from e
    os.makedirs(os.path.dirname(target), exist_ok=True)
    tmp = tempfile.mkdtemp(prefix=".converting-", dir=os.path.dirname(target))
    try:
        # OpenAI weights are always QuickGELU, whatever a repo's side config claims.
        official = repo_id == source
        with warnings.catch_warnings():  # load_dir below raises the clearer error for it
            warnings.simplefilter("ignore", MissingTokenizerWarning)
            convert(path, tmp, name=config.name, activation="quick_gelu" if official else None)
        if not is_converted(target):  # another process may have finished first
            if os.path.islink(target):  # a link planted under the name: replaced, not followed
                os.remove(target)
            os.replace(tmp, target)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    return load_dir(target)


def tiny_random(seed: int = 0) -> LoadedCLIP:
    """Tiny random-weight CLIP for tests (``load("tiny-random")`` is seed 0): RANDOM WEIGHTS,
    test fixture, not CLIP."""
    from rzjax.clip.model import init_params

    config = model(RANDOM_FIXTURE).config
    params = init_params(config, jax.random.PRNGKey(seed))
    tok = Tokenizer.from_bpe_gz() if find_bpe_gz() else Tokenizer.bytes_only()
    return LoadedCLIP(params, config, tok)
