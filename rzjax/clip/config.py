"""CLIP model configurations (frozen dataclasses) and derived quantities."""

from __future__ import annotations

import dataclasses
from typing import Any, NamedTuple

from rzjax import validate

# The model rzjax scores frames with unless told otherwise: ViT-B/32, the paper's CLIP.
DEFAULT_MODEL = "ViT-B-32"
RANDOM_FIXTURE = "tiny-random"  # the random-weight test fixture's model name
RANDOM_FIXTURE_LABEL = f"{RANDOM_FIXTURE} (RANDOM WEIGHTS, test fixture, not CLIP)"
ACTIVATIONS = ("quick_gelu", "gelu")
# Longest sequence of the fused Pallas attention kernel: it keeps a [T_pad, T_pad] fp32 score
# tile on chip, which beyond 256 tokens does not fit (rzjax.clip.pallas_attention).
PALLAS_MAX_SEQ = 256
# The attention kernels of ``rzjax.clip.layers.attention`` ("auto" picks one per device and
# dtype); ``RewardZeroConfig.clip_attention`` and the CLIs' --clip-attention choose from these.
ATTENTION_IMPLS = ("auto", "xla", "cudnn", "pallas")

# OpenAI preprocessing constants (openai/CLIP clip/clip.py `_transform`).
CLIP_MEAN = (0.48145466, 0.4578275, 0.40821073)
CLIP_STD = (0.26862954, 0.26130258, 0.27577711)


@dataclasses.dataclass(frozen=True)
class CLIPConfig:
    """Hyper-parameters of a ViT CLIP model; hashable, so usable as a static jit argument."""

    name: str
    image_size: int
    patch_size: int
    vision_width: int
    vision_layers: int
    vision_heads: int
    text_width: int
    text_layers: int
    text_heads: int
    embed_dim: int
    context_length: int = 77
    vocab_size: int = 49408
    activation: str = "quick_gelu"
    random_fixture: bool = False
    mlp_ratio: int = 4
    ln_eps: float = 1e-5

    def __post_init__(self):
        validate.check_fields(self, RULES)
        if self.image_size % self.patch_size:
            validate.fail(self, "patch_size", f"must divide image_size={self.image_size}")
        for tower in ("vision", "text"):
            heads = getattr(self, f"{tower}_heads")
            if getattr(self, f"{tower}_width") % heads:
                validate.fail(self, f"{tower}_width", f"must be divisible by {tower}_heads={heads}")

    @property
    def grid(self) -> int:
        """Patches per image side."""
        return self.image_size // self.patch_size

    @property
    def vision_tokens(self) -> int:
        """Vision sequence length including the class token."""
        return self.grid**2 + 1

    @property
    def label(self) -> str:
        """Name to log; says RANDOM WEIGHTS for test fixtures (see `describe`)."""
        return describe(self)

    def to_dict(self) -> dict:
        """Plain-dict form for JSON."""
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, d: dict) -> CLIPConfig:
        """Inverse of `to_dict`; unknown keys raise a ValueError naming them."""
        validate.check_known(d, validate.field_names(cls), "CLIPConfig keys")
        return cls(**d)


_POSITIVE = validate.at_least(1)
# What every field allows beyond its type (rzjax.validate; tests keep the table complete).
RULES = {
    "name": validate.Rule("a non-empty name", lambda v: bool(v.strip())),
    **{f: _POSITIVE for f in ("image_size", "patch_size", "vision_width", "vision_layers",
                              "vision_heads", "text_width", "text_layers", "text_heads",
                              "embed_dim", "vocab_size", "mlp_ratio")},
    "context_length": validate.at_least(2),  # start and end tokens
    "activation": validate.one_of(ACTIVATIONS),
    "ln_eps": validate.above(0),
}


class _Model(NamedTuple):
    config: CLIPConfig
    source: str | None  # Hugging Face repo of the weights; None: random weights (seed 0)


# Every CLIP model `rzjax.clip.load` knows, by name. The hub repos are those open_clip's `openai`
# tags point at (OpenAI key names); "tiny-random" is the random-weight test fixture.
_MODELS: dict[str, _Model] = {
    "ViT-B-32": _Model(CLIPConfig("ViT-B-32", 224, 32, 768, 12, 12, 512, 12, 8, 512),
                       "timm/vit_base_patch32_clip_224.openai"),
    "ViT-B-16": _Model(CLIPConfig("ViT-B-16", 224, 16, 768, 12, 12, 512, 12, 8, 512),
                       "timm/vit_base_patch16_clip_224.openai"),
    "ViT-L-14": _Model(CLIPConfig("ViT-L-14", 224, 14, 1024, 24, 16, 768, 12, 12, 768),
                       "timm/vit_large_patch14_clip_224.openai"),
    RANDOM_FIXTURE: _Model(CLIPConfig("tiny", 32, 8, 64, 2, 2, 64, 2, 2, 32, random_fixture=True),
                           None),
}
# Architectures by their config name ("tiny" is the fixture's), for `get_config`.
_CONFIGS = {m.config.name: m.config for m in _MODELS.values()}


def model_names() -> tuple[str, ...]:
    """Names accepted by `rzjax.clip.load` (the CLI's --clip choices)."""
    return tuple(_MODELS)


def model(name: str) -> _Model:
    """(config, hub source) of the model `name`; an unknown name raises a ValueError."""
    if name not in _MODELS:
        hint = f" (the random-weight fixture is {RANDOM_FIXTURE!r})" if name == "tiny" else ""
        raise ValueError(f"unknown CLIP model {name!r}{hint}; valid names: {list(_MODELS)}")
    return _MODELS[name]


def config_names() -> tuple[str, ...]:
    """Names accepted by `get_config` (architectures; the fixture's is "tiny")."""
    return tuple(_CONFIGS)


def get_config(name: str = DEFAULT_MODEL, **overrides) -> CLIPConfig:
    """Config by name ("ViT-B-32", "ViT-B-16", "ViT-L-14", "tiny"); fields overridable."""
    if name not in _CONFIGS:
        raise ValueError(f"unknown CLIP model {name!r}; valid names: {list(_CONFIGS)}")
    return dataclasses.replace(_CONFIGS[name], **overrides)


def describe(config: CLIPConfig) -> str:
    """Human-readable model name for logs; random-weight fixtures say so loudly."""
    if config.random_fixture and config.name == "tiny":
        return f"{RANDOM_FIXTURE_LABEL} [{config.name}]"
    if config.random_fixture:  # a full-size architecture with random weights (benchmarks)
        return f"{config.name} architecture, RANDOM WEIGHTS (test fixture, not CLIP)"
    return f"CLIP {config.name} ({config.activation})"


def has_random_weights(model: Any) -> bool:
    """Whether `model` (a ``LoadedCLIP``, a ``ClipEmbedder``: anything whose ``config`` is a
    ``CLIPConfig``) holds random weights, a test fixture whose scores mean nothing; False for
    None and for other image/text models."""
    config = getattr(model, "config", None)
    return isinstance(config, CLIPConfig) and config.random_fixture


def image_flops(config: CLIPConfig) -> float:
    """Matmul FLOPs (2 per multiply-add) of one image-tower forward: 8.82e9 for ViT-B/32."""
    n, w = config.vision_tokens, config.vision_width
    patch = config.grid**2 * 3 * config.patch_size**2 * w * 2
    per_layer = n * w * w * (3 + 1 + 2 * config.mlp_ratio) * 2 + 2 * n * n * w * 2
    return float(patch + config.vision_layers * per_layer + w * config.embed_dim * 2)


def text_flops(config: CLIPConfig) -> float:
    """Matmul FLOPs of one text-tower forward over the full context (5.96e9 for ViT-B/32)."""
    n, w = config.context_length, config.text_width
    per_layer = n * w * w * (3 + 1 + 2 * config.mlp_ratio) * 2 + 2 * n * n * w * 2
    return float(config.text_layers * per_layer + w * config.embed_dim * 2)
