"""On-disk cache of robot models built from example-robot-data (so GPU hosts need no package)."""

from __future__ import annotations

import hashlib
import inspect
from collections.abc import Callable
from pathlib import Path
from types import ModuleType

from rzjax import atomic, caches


def cache_dir() -> Path:
    """``$RZJAX_CACHE_DIR/robots`` or ``~/.cache/rzjax/robots``."""
    return Path(caches.cache_root("robots"))


def example_robot_data_dir() -> Path:
    """The example-robot-data ``robots/`` folder, or a clear error naming the fix."""
    import importlib.util

    for site in map(Path, __import__("sys").path):
        cand = site / "cmeel.prefix" / "share" / "example-robot-data" / "robots"
        if cand.is_dir():
            return cand
    if importlib.util.find_spec("example_robot_data") is not None:
        import example_robot_data  # type: ignore[import-not-found]

        return Path(example_robot_data.getModelPath("")) / "robots"
    raise FileNotFoundError(
        "example-robot-data is not installed and no cached robot model was found in "
        f"{cache_dir()}; run `pip install example-robot-data` (or copy a cache built on another "
        "machine there, or point RZJAX_CACHE_DIR at one)."
    )


def source_key(prefix: str, builder: ModuleType, *inputs) -> str:
    """A cache key that changes with the builder module's source, ``inputs`` and MuJoCo.

    Deriving the key from what the build reads (instead of a hand-bumped version) means an edit
    to the build can never load a stale cached model. ``inputs`` are the values the module
    imports from elsewhere (constants); their ``repr`` enters the hash. example-robot-data's
    files do not: the cache exists for hosts without that package.
    """
    import mujoco

    text = "\n".join([inspect.getsource(builder), repr(inputs), mujoco.__version__])
    return f"{prefix}_{hashlib.sha256(text.encode()).hexdigest()[:12]}"


def cached_xml(key: str, build: Callable[[], str]) -> str:
    """Return the MJCF text cached under ``key``, building and storing it on a miss."""
    path = cache_dir() / f"{key}.xml"
    if path.is_file():
        return path.read_text()
    xml = build()
    path.parent.mkdir(parents=True, exist_ok=True)
    atomic.write_text(path, xml)  # a unique temp file: parallel builders never mix entries
    return xml
