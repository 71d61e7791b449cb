"""CLIP weights and configs are checked at load: dtype of every tensor, every config value; one
error naming the file (the train CLI prints it in one line, no traceback)."""

import json
import os

import numpy as np
import pytest

from rzjax import clip, train_cli
from rzjax.clip import conversion, hub
from rzjax.clip.checkpoint import expected_keys

CFG = clip.get_config("tiny")


def _state_dict(seed: int = 0) -> dict[str, np.ndarray]:
    """A random OpenAI-named state dict of the tiny architecture (no torch needed)."""
    rng = np.random.default_rng(seed)
    sd = {k: (0.05 * rng.normal(size=shape)).astype(np.float32)
          for k, shape in expected_keys(CFG, "openai").items()}
    sd["logit_scale"] = np.asarray(np.log(1 / 0.07), np.float32)
    return sd


def _save(sd, path) -> str:
    from safetensors.numpy import save_file

    save_file(sd, str(path))
    return str(path)


@pytest.fixture
def converted(tmp_path):
    """A converted tiny folder (params.safetensors + config.json)."""
    return conversion.convert(_save(_state_dict(), tmp_path / "m.safetensors"),
                               str(tmp_path / "out"))


@pytest.mark.parametrize("dtype", [np.bool_, np.int32])
def test_convert_refuses_non_float_weights(tmp_path, dtype):
    sd = _state_dict()
    sd["visual.proj"] = (sd["visual.proj"] > 0).astype(dtype)  # right shape, wrong kind
    path = _save(sd, tmp_path / "m.safetensors")
    with pytest.raises(ValueError, match=f"{path}: tensor 'visual.proj' has dtype "
                                         f"{np.dtype(dtype).name}, weights must be floating"):
        conversion.convert(path, str(tmp_path / "out"))
    assert not (tmp_path / "out" / "params.safetensors").exists()


@pytest.mark.parametrize("dtype", [np.bool_, np.int32, np.float16])
def test_load_refuses_a_converted_file_with_other_dtypes(converted, dtype):
    from safetensors.numpy import load_file, save_file

    params = os.path.join(converted, "params.safetensors")
    flat = load_file(params)
    flat["text.token_emb"] = (flat["text.token_emb"] > 0).astype(dtype)
    save_file(flat, params)
    with pytest.raises(ValueError) as e:
        clip.load_dir(converted)
    msg = str(e.value)
    assert msg.startswith(f"{params}: tensor 'text.token_emb' has dtype") and "float32" in msg


@pytest.mark.parametrize("change, names", [
    ({"patch_size": 0}, "CLIPConfig.patch_size=0: must be an int >= 1"),
    ({"patch_size": 5}, "CLIPConfig.patch_size=5: must divide image_size=32"),
    ({"vision_heads": 3}, "vision_width=64: must be divisible by vision_heads=3"),
    ({"patch_size": "8"}, "CLIPConfig.patch_size='8': must be an int >= 1"),
    ({"ln_eps": -1.0}, "ln_eps=-1.0"),
    ({"activation": "relu"}, "activation='relu': must be one of 'quick_gelu', 'gelu'"),
])
def test_load_refuses_an_impossible_config_naming_the_file(converted, change, names):
    path = os.path.join(converted, "config.json")
    with open(path) as f:
        meta = json.load(f)
    meta["config"].update(change)
    with open(path, "w") as f:
        json.dump(meta, f)
    with pytest.raises(ValueError) as e:
        clip.load_dir(converted)
    msg = str(e.value)
    assert msg.startswith(f"{path} is corrupt or impossible (") and names in msg, msg
    assert "\n" not in msg


def test_train_cli_prints_one_line_for_an_impossible_cached_model(converted, tmp_path,
                                                                   monkeypatch, capsys):
    name, source = "ViT-B-32", clip.config.model("ViT-B-32").source
    target = os.path.join(str(tmp_path / "cache"), "clip",
                          hub.cache_key(name, source, "open_clip_model.safetensors", None))
    os.makedirs(os.path.dirname(target))
    os.rename(converted, target)
    path = os.path.join(target, "config.json")
    with open(path) as f:
        meta = json.load(f)
    meta["config"]["patch_size"] = 0  # once a ZeroDivisionError traceback
    with open(path, "w") as f:
        json.dump(meta, f)
    monkeypatch.setenv("RZJAX_CACHE_DIR", str(tmp_path / "cache"))
    code = train_cli.main(["--task", "point_mass", "--reward", "dense+zero", "--clip", name,
                           "--out", str(tmp_path / "run"), "--no-progress"])
    err = capsys.readouterr().err
    assert code == 1 and err.startswith("error: ") and len(err.strip().splitlines()) == 1, err
    assert path in err and "patch_size=0" in err and "Traceback" not in err
    assert not (tmp_path / "run").exists()
