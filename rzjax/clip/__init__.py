"""Flax-free JAX CLIP (OpenAI ViT CLIP): model, preprocessing, tokenizer, weight conversion."""

from rzjax.clip import checks
from rzjax.clip.checkpoint import CheckpointError
from rzjax.clip.config import (
    DEFAULT_MODEL,
    RANDOM_FIXTURE,
    RANDOM_FIXTURE_LABEL,
    CLIPConfig,
    config_names,
    describe,
    get_config,
    has_random_weights,
    image_flops,
    model_names,
    text_flops,
)
from rzjax.clip.hub import (
    LoadedCLIP,
    WeightsUnavailableError,
    cache_root,
    load,
    load_dir,
    tiny_random,
)
from rzjax.clip.model import (
    embed_frames,
    encode_image,
    encode_text,
    init_params,
    logits,
    num_params,
)
from rzjax.clip.preprocess import preprocess
from rzjax.clip.tokenizer import Tokenizer

__all__ = [
    "DEFAULT_MODEL", "RANDOM_FIXTURE", "RANDOM_FIXTURE_LABEL", "CLIPConfig", "CheckpointError",
    "LoadedCLIP", "Tokenizer", "WeightsUnavailableError", "cache_root", "checks", "config_names",
    "describe", "embed_frames", "encode_image", "encode_text", "get_config", "has_random_weights",
    "image_flops", "init_params", "load", "load_dir", "logits", "model_names", "num_params",
    "preprocess", "text_flops", "tiny_random",
]
