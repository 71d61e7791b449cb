"""Completion-sense mini benchmark (Reward-Zero §4.1) — thin CLI over ``rzjax.completion``.

python bench/completion_sense.py --quick                  # CPU pipeline check, tiny-random
python bench/completion_sense.py --clip ViT-B-32          # real converted CLIP weights
"""

import sys

from rzjax.completion.cli import main

if __name__ == "__main__":
    sys.exit(main())
