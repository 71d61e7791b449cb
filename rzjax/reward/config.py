"""Frozen configuration of the Reward-Zero reward (potential, shaping, invocation)."""

from __future__ import annotations

import dataclasses

from rzjax import validate
from rzjax.clip.config import ATTENTION_IMPLS as CLIP_ATTENTION

POTENTIALS = ("clip_direct", "vlmrm", "caption", "oracle")
R_BASES = ("difference", "potential")
SHAPING_MODES = ("zero", "dense+zero")  # how R joins the env reward (RewardZeroConfig.mode)
# A run's reward mode: "dense" (no Reward-Zero: ExperimentConfig.reward is None) or a shaping
# mode (ExperimentConfig.reward.mode); config_for_mode and mode_of translate, both ways.
DENSE = "dense"
REWARD_MODES = (DENSE, *SHAPING_MODES)
TAU_MODES = ("absolute", "relative")  # the scale tau and k are read on (shaping.threshold)
CLIP_DTYPES = ("auto", "float32", "bfloat16")
# Largest reward frame side. CLIP resizes every frame to its input size (224 px), and each env
# renders one frame per reward step, so bigger frames only cost memory (a huge side runs out of
# it, after a long compile); refusing them in the config fails before anything is built.
MAX_RESOLUTION = 2048


@dataclasses.dataclass(frozen=True)
class RewardZeroConfig:
    """Everything that defines the Reward-Zero reward; hashable, so usable as a static arg.

    Attributes:
      potential: "clip_direct" (paper's default: alpha*cos(s, goal) - (1-alpha)*cos(s, s0)),
        "vlmrm" (VLM-RM goal-baseline projection, needs ``baseline_prompts``), "caption"
        (caption-embedding vs goal-embedding cosine, needs a ``caption_fn``) or "oracle"
        (the env's ground-truth ``progress(state)``; no rendering, no CLIP: a mechanism check).
      alpha: CLIP-direct goal weight; 1.0 is plain goal similarity.
      vlmrm_alpha: VLM-RM projection strength (0 = plain cosine, 1 = only the goal-baseline
        direction counts).
      baseline_prompts: VLM-RM baseline sentences (e.g. "a robot arm and a cube on a table").
      r_base: "difference" (Phi_t - Phi_{t-1}, potential-based shaping) or "potential" (Phi_t).
      beta: completion-bonus weight. The paper's method section quotes 0.5, its experiments
        and ablation (0.05 / 0.1 / 0.2) use 0.1; we default to the experiments' 0.1.
      tau: activation threshold of sigma(k (Phi_hat - tau)); paper default 0.7.
      k: activation steepness; paper default 10.
      tau_mode: the scale ``tau`` and ``k`` are read on. "absolute" (the paper's):
        Phi_hat = Phi. "relative": Phi_hat = (Phi - Phi(s0)) / tau_span, the fraction of the
        way from the episode's start potential to the goal (tau = 0.7: 70 % of the way), so
        the bonus fires in any potential's own range; ``rzjax.reward.shaping.threshold``.
      tau_span: Phi(goal) - Phi(s0) of a reference episode, the potential's rise from start to
        goal (relative mode only; > 0). None: the oracle's own span (oracle_goal -
        oracle_start); CLIP potentials calibrate it in ``RewardZero.create`` from reference
        start and goal states (``rzjax.reward.calibration``).
      oracle_start, oracle_goal: the oracle potential's Phi at progress 0 and 1
        (Phi = start + (goal - start) * progress); the defaults give progress itself, other
        values put the oracle into another potential's range (e.g. CLIP-direct's).
      weight: w in r = r_env + w * R ("dense+zero" mode).
      mode: "dense+zero" adds w*R to the env reward, "zero" uses R alone.
      interval: the potential is recomputed every ``interval`` env steps (global counter) and
        held in between; the paper used 25 (ablation 50); 1 is our default.
      resolution: render size (square) fed to CLIP; None = the CLIP model's input size; at
        most ``MAX_RESOLUTION`` (2048).
      clip_dtype: CLIP compute dtype; "auto" = bfloat16 on GPU, float32 elsewhere.
      clip_attention: CLIP attention kernel ("auto" = on GPU in bf16 the fused Pallas kernel
        up to 256 tokens and cuDNN beyond, else XLA; or "xla", "cudnn", "pallas"; docs/clip.md).
      chunk_size: render+embed at most this many envs at once (bounds memory); None = all.
      shadows: cast the renderer's hard shadows in the reward's frames (about 1.5x faster
        rendering without them; CLIP sees flatter frames).
    """

    potential: str = "clip_direct"
    alpha: float = 0.7
    vlmrm_alpha: float = 0.5
    baseline_prompts: tuple[str, ...] = ()
    r_base: str = "difference"
    beta: float = 0.1
    tau: float = 0.7
    k: float = 10.0
    tau_mode: str = "absolute"
    tau_span: float | None = None
    oracle_start: float = 0.0
    oracle_goal: float = 1.0
    weight: float = 1.0
    mode: str = "dense+zero"
    interval: int = 1
    resolution: int | None = None
    clip_dtype: str = "auto"
    clip_attention: str = "auto"
    chunk_size: int | None = None
    shadows: bool = True

    def __post_init__(self):
        validate.check_fields(self, RULES)
        if self.potential == "vlmrm" and not self.baseline_prompts:
            validate.fail(self, "baseline_prompts",
                          'potential="vlmrm" needs at least one baseline prompt')
        if self.oracle_goal <= self.oracle_start:
            validate.fail(self, "oracle_goal", f"must be > oracle_start={self.oracle_start:g} "
                          "(the oracle potential rises with progress)")

    @property
    def uses_clip(self) -> bool:
        """Whether this configuration renders frames and runs CLIP."""
        return self.potential != "oracle"

    @property
    def oracle_span(self) -> float:
        """The oracle potential's rise from progress 0 to progress 1."""
        return self.oracle_goal - self.oracle_start


# What every field allows beyond its type (rzjax.validate; tests keep the table complete).
RULES = {
    "potential": validate.one_of(POTENTIALS),
    "alpha": validate.between(0, 1),
    "vlmrm_alpha": validate.between(0, 1),
    "baseline_prompts": validate.each(validate.SENTENCE),
    "r_base": validate.one_of(R_BASES),
    "beta": validate.at_least(0),
    "tau": validate.ANY,
    "k": validate.above(0),
    "tau_mode": validate.one_of(TAU_MODES),
    "tau_span": validate.Rule("> 0 (the potential's rise from the start to the goal)",
                              lambda v: v > 0),
    "oracle_start": validate.ANY,
    "oracle_goal": validate.ANY,
    "weight": validate.ANY,
    "mode": validate.one_of(SHAPING_MODES),
    "interval": validate.at_least(1),
    "resolution": validate.between(
        8, MAX_RESOLUTION, "rzjax.reward.config.MAX_RESOLUTION: CLIP resizes frames to its 224 px "
        "input, so use None (the model's size) or a few hundred pixels"),
    "clip_dtype": validate.one_of(CLIP_DTYPES),
    "clip_attention": validate.one_of(CLIP_ATTENTION),
    "chunk_size": validate.at_least(1),
}

def config_for_mode(mode: str, base: RewardZeroConfig | None = None) -> RewardZeroConfig | None:
    """The ``ExperimentConfig.reward`` of reward mode ``mode``: None for "dense", else ``base``
    (default ``RewardZeroConfig()``) with that mode; another mode raises ValueError."""
    if mode not in REWARD_MODES:
        raise ValueError(f"reward={mode!r} is not one of {', '.join(REWARD_MODES)}")
    if mode == DENSE:
        return None
    return dataclasses.replace(base or RewardZeroConfig(), mode=mode)


def mode_of(config: RewardZeroConfig | None) -> str:
    """The reward mode of an ``ExperimentConfig.reward``: "dense" for None, else its mode."""
    return DENSE if config is None else config.mode


DENSE_LABEL = "none (dense reward)"
ORACLE_LABEL = "oracle progress (ground truth, not CLIP)"


def describe(config: RewardZeroConfig | None, model: str | None = None) -> str:
    """The reward-model label every log line, table and plot carries.

    ``config`` None is the dense reward alone; the oracle potential needs no model; otherwise
    ``model`` is the image/text model's own label (``rzjax.clip.describe``, an embedder's
    ``name``), which random-weight fixtures spell as such.
    """
    if config is None:
        return DENSE_LABEL
    if not config.uses_clip:
        return ORACLE_LABEL
    if not model:
        raise ValueError(f"potential={config.potential!r} scores frames with a model: pass its "
                         "label (rzjax.clip.describe(config), or the embedder's name)")
    return model
