"""What the notebooks share: the size switch, their output folder and the CLIP model they use.

    from rzjax.notebook import load_clip, output_dir, small_mode

    SMALL = small_mode()                  # edit to SMALL = False for the full-size run
    OUT = output_dir("01_quickstart")     # absolute: ./notebook_outputs/01_quickstart
    clip_model = load_clip(SMALL)         # real ViT-B/32, or the labelled random-weight fixture
"""

from __future__ import annotations

import os
from pathlib import Path

SMALL_ENV = "RZJAX_NOTEBOOK_SMALL"
OUT_ENV = "RZJAX_NOTEBOOK_OUT"
DEFAULT_OUT = "notebook_outputs"

__all__ = ["DEFAULT_OUT", "OUT_ENV", "SMALL_ENV", "announce", "load_clip", "output_dir",
           "random_weights_warning", "small_mode"]


def small_mode() -> bool:
    """True when ``RZJAX_NOTEBOOK_SMALL=1`` or ``CI`` is set: tiny sizes, only checks it runs."""
    return (os.environ.get(SMALL_ENV, "0") == "1"
            or os.environ.get("CI", "").lower() in ("1", "true"))


def output_dir(notebook: str) -> Path:
    """The notebook's absolute output folder (created): ``$RZJAX_NOTEBOOK_OUT`` or
    ``./notebook_outputs``, then ``notebook``."""
    # Absolute because the checkpointer (orbax) refuses relative paths, and so that the folder
    # printed in the notebook stays valid if the kernel changes directory later.
    root = Path(os.environ.get(OUT_ENV) or DEFAULT_OUT).expanduser().resolve()
    out = root / notebook
    out.mkdir(parents=True, exist_ok=True)
    return out


def random_weights_warning(label: str) -> str:
    """The Markdown warning shown wherever the random-weight fixture scores frames."""
    return (f"**⚠ The reward model is {label}.** These are RANDOM WEIGHTS, a test fixture, not "
            "CLIP: every potential below is noise and only shows that the pipeline runs. Set "
            "SMALL = False with real weights cached for meaningful numbers.")


def announce(markdown: str) -> None:
    """Show ``markdown`` as a rendered cell output in IPython, else print it."""
    try:
        from IPython import get_ipython
        from IPython.display import Markdown, display
    except ImportError:
        print(markdown)
        return
    if get_ipython() is None:  # plain python: display() would print the object's repr
        print(markdown)
    else:
        display(Markdown(markdown))


def load_clip(small: bool, name: str | None = None):
    """``name``'s real weights (default ``rzjax.clip.DEFAULT_MODEL``), or the random-weight
    fixture when ``small`` or none are cached; says which (a loud warning for the fixture)."""
    from rzjax import clip as rzclip

    name = name or rzclip.DEFAULT_MODEL
    try:  # cached conversion, else download + convert (docs/clip.md for offline machines)
        model = rzclip.load(rzclip.RANDOM_FIXTURE if small else name)
    except rzclip.WeightsUnavailableError as err:
        print(err)  # names the command that fetches the weights elsewhere
        model = rzclip.load(rzclip.RANDOM_FIXTURE)
    label = rzclip.describe(model.config)
    if model.config.random_fixture:
        announce(random_weights_warning(label))
    else:
        print("reward model:", label)
    return model
