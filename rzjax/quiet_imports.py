"""Drop mujoco.mjx's "Failed to import warp / mujoco_warp" prints, and nothing else.

mujoco 3.17's `mujoco/mjx/warp/__init__.py` `print`s (stdout, not logging or warnings) one line
per missing optional GPU backend (NVIDIA Warp) whenever `mujoco.mjx` is imported, which brax
does on import. rzjax never uses that backend, and users read the lines as errors.

`install()` adds a one-shot import hook: when `mujoco.mjx.warp` is first imported, by rzjax,
brax or the user, its module body runs with stdout captured, and every captured line except
those two notices is written back. It costs nothing until then and does nothing when mjx was
already imported. Importing rzjax installs nothing: every rzjax command line installs it as it
starts (`rzjax.cli.run_main`); a notebook or script may call `install()` itself before it
imports brax or mujoco.mjx. rzjax's own modules import brax and mujoco.mjx inside `quiet()`, a
block that filters stdout only while it runs: importing any rzjax module prints nothing.
"""

from __future__ import annotations

import contextlib
import importlib.abc
import importlib.machinery
import io
import sys
from collections.abc import Iterator, Sequence

WARP_MODULE = "mujoco.mjx.warp"
WARP_NOTICES = ("Failed to import warp:", "Failed to import mujoco_warp:")


def quiet() -> contextlib.AbstractContextManager:
    """Stdout with mujoco.mjx's two optional-backend notices dropped (``filtered_stdout``).

    rzjax wraps its own imports of brax and mujoco.mjx in it, so importing rzjax prints
    nothing; it changes nothing once mujoco.mjx is imported, and nothing outlives the block.
    """
    return filtered_stdout(WARP_NOTICES)


@contextlib.contextmanager
def filtered_stdout(prefixes: Sequence[str]) -> Iterator[None]:
    """Capture stdout; on exit write back every line that does not start with `prefixes`."""
    buf = io.StringIO()
    try:
        with contextlib.redirect_stdout(buf):
            yield
    finally:
        kept = [ln for ln in buf.getvalue().splitlines(keepends=True)
                if not ln.startswith(tuple(prefixes))]
        if kept:
            sys.stdout.write("".join(kept))


class _QuietLoader(importlib.abc.Loader):
    """Runs another loader's `exec_module` inside `filtered_stdout`."""

    def __init__(self, inner: importlib.abc.Loader):
        self._inner = inner

    def __getattr__(self, name):
        # get_resource_reader, is_package, ... of the wrapped loader keep working.
        return getattr(self._inner, name)

    def create_module(self, spec):
        """Delegate module creation to the wrapped loader."""
        return self._inner.create_module(spec)

    def exec_module(self, module):
        """Run the module body with the warp notices filtered out of stdout."""
        with filtered_stdout(WARP_NOTICES):
            self._inner.exec_module(module)


class _WarpNoticeFinder(importlib.abc.MetaPathFinder):
    """Finds `mujoco.mjx.warp` through the normal path finder and wraps its loader, once."""

    def find_spec(self, fullname, path, target=None):
        """Spec of mujoco.mjx.warp with a quiet loader; None for every other module."""
        if fullname != WARP_MODULE:
            return None
        uninstall()  # one-shot: later imports of the module are plain
        spec = importlib.machinery.PathFinder.find_spec(fullname, path, target)
        if spec is not None and spec.loader is not None:
            spec.loader = _QuietLoader(spec.loader)
        return spec


def install() -> None:
    """Add the hook unless mujoco.mjx.warp is already imported or the hook is present."""
    if WARP_MODULE in sys.modules or any(isinstance(f, _WarpNoticeFinder) for f in sys.meta_path):
        return
    sys.meta_path.insert(0, _WarpNoticeFinder())


def uninstall() -> None:
    """Remove the hook (no-op when absent)."""
    sys.meta_path[:] = [f for f in sys.meta_path if not isinstance(f, _WarpNoticeFinder)]
