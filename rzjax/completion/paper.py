"""What the Reward-Zero paper (arXiv 2603.09331, §4.1, Tables 1-2) states about its benchmark.

Numbers here are *quoted*, never measured; the report writer labels them so.
"""

from __future__ import annotations

import dataclasses

__all__ = [
    "EPISODES",
    "PAPER_GOALS",
    "PAPER_ROWS",
    "PAPER_STAGES",
    "PAPER_TASK_NAMES",
    "TASK_ORDER",
    "PaperRow",
    "episodes_per_task",
]

# Completion stages of each keyframe (Table 1: "0, 33, 66, 100").
PAPER_STAGES: tuple[float, ...] = (0.0, 0.33, 0.66, 1.0)

# The paper's task order (its table rows); the distractor of a task is the next present task's
# goal (cyclic), so every task gets a goal about different objects.
TASK_ORDER = ("open_drawer", "anymal_reach", "push_cube", "peg_insertion", "stack_cube")

# rzjax task name -> ManiSkill env name used in the paper.
PAPER_TASK_NAMES: dict[str, str] = {
    "open_drawer": "OpenCabinetDrawer",
    "anymal_reach": "AnymalC-Reach",
    "push_cube": "PushCube",
    "peg_insertion": "PegInsertionSide",
    "stack_cube": "StackCube",
}

# Goal descriptions of Table 1 (end-state phrasing, deliberately not action commands).
PAPER_GOALS: dict[str, str] = {
    "open_drawer": "The cabinet drawer is fully open",
    "anymal_reach": "The quadruped robot is at the target position",
    "push_cube": "The cube is at the target position",
    "peg_insertion": "The peg is fully inserted into the hole",
    "stack_cube": "The red cube is stacked on the green cube",
}

# The paper's six episodes, in its row order: (task, episode index within the task).
# OpenCabinetDrawer appears twice "to test consistency across different initial configurations".
EPISODES: tuple[tuple[str, int], ...] = (
    ("open_drawer", 0),
    ("open_drawer", 1),
    ("anymal_reach", 0),
    ("push_cube", 0),
    ("peg_insertion", 0),
    ("stack_cube", 0),
)


def episodes_per_task(tasks: tuple[str, ...] | list[str]) -> dict[str, int]:
    """Episodes of each task in the paper's set (a task outside the paper gets one)."""
    return {t: max(1, sum(1 for tt, _ in EPISODES if tt == t)) for t in tasks}


@dataclasses.dataclass(frozen=True)
class PaperRow:
    """One row of the paper's Table 2 (18 transitions, 6 episodes, A30 GPU latency)."""

    method: str
    fta: int  # out of 18
    jump: int  # out of 6
    mono: int  # episodes fully monotonic, out of 6
    latency: str  # as printed


PAPER_ROWS: tuple[PaperRow, ...] = (
    PaperRow("VLM-caption (Qwen2.5-VL-3B + MiniLM), progress-description", 12, 5, 2, "~2 s"),
    PaperRow("VLM-caption (Qwen2.5-VL-3B + MiniLM), observe-only", 12, 6, 1, "~2 s"),
    PaperRow("VLM-caption (Qwen2.5-VL-3B + MiniLM), evidence-gating", 0, 0, 0, "~2 s"),
    PaperRow("CLIP-direct (ViT-B/32), alpha=0.7, with baseline penalty", 13, 6, 2, "~5 ms"),
)
PAPER_TRANSITIONS = 18
PAPER_EPISODES = 6
PAPER_LATENCY_CLIP_S = 0.005  # "~5 ms" per frame, single A30
