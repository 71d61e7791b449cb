"""Weight conversion (transformers / OpenAI names), the CLI, load() with its cache and errors."""

import json
import os
import shutil

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from clip_fixtures import hf_reference, hf_state_dict, hf_to_openai_names, random_hf_model
from clip_fixtures import random_tokens as make_tokens

import rzjax.clip as clip
from rzjax.clip import config as clip_config
from rzjax.clip import conversion
from rzjax.clip import convert as convert_mod
from rzjax.clip.checkpoint import CheckpointError, state_dict_to_params
from rzjax.clip.io import PickleRefusedError

pytest.importorskip("transformers")
CFG = clip.get_config("tiny")


@pytest.fixture(scope="module")
def hf_model():
    return random_hf_model(CFG, seed=5)


@pytest.fixture(scope="module")
def reference(hf_model):
    px = np.random.default_rng(0).normal(size=(2, 32, 32, 3)).astype(np.float32)
    tok = make_tokens(3, seed=1)
    return px, tok, hf_reference(hf_model, px, tok)


def _assert_matches(loaded, reference):
    px, tok, (ref_img, ref_txt, ref_logits) = reference
    cfg = loaded.config
    img = jax.jit(lambda p, x: clip.encode_image(p, x, cfg))(loaded.params, jnp.asarray(px))
    txt = jax.jit(lambda p, t: clip.encode_text(p, t, cfg))(loaded.params, jnp.asarray(tok))
    np.testing.assert_allclose(img, ref_img, atol=1e-4, rtol=0)
    np.testing.assert_allclose(txt, ref_txt, atol=1e-4, rtol=0)
    np.testing.assert_allclose(clip.logits(loaded.params, img, txt), ref_logits, atol=1e-4, rtol=0)


def _write_openai_file(hf_model, path, mutate=None):
    from safetensors.numpy import save_file

    sd = hf_to_openai_names(hf_state_dict(hf_model), CFG)
    if mutate:
        mutate(sd)
    save_file(sd, path)
    return path


def test_save_pretrained_safetensors_roundtrip(hf_model, reference, tmp_path, capsys):
    hf_model.save_pretrained(tmp_path / "hf", safe_serialization=True)
    assert (tmp_path / "hf" / "model.safetensors").exists()
    assert convert_mod.main([str(tmp_path / "hf"), "--out", str(tmp_path / "out")]) == 0
    assert "(hf names)" in capsys.readouterr().out
    loaded = clip.load_dir(str(tmp_path / "out"))
    assert loaded.config.text_heads == CFG.text_heads  # read from config.json, not width // 64
    meta = json.loads((tmp_path / "out" / "config.json").read_text())
    assert meta["source"]["format"] == "hf"
    _assert_matches(loaded, reference)


def test_pytorch_bin_needs_opt_in(hf_model, reference, tmp_path, capsys):
    torch = pytest.importorskip("torch")
    # transformers 5 only writes safetensors; a pytorch_model.bin is a torch.save'd state dict.
    hf_model.save_pretrained(tmp_path / "hf")
    os.remove(tmp_path / "hf" / "model.safetensors")
    bin_path = tmp_path / "hf" / "pytorch_model.bin"
    torch.save(hf_model.state_dict(), bin_path)
    # The library names its argument, the command line its flag.
    with pytest.raises(PickleRefusedError, match="allow_pickle=True") as folder:
        conversion.convert(str(tmp_path / "hf"), str(tmp_path / "out"))
    assert folder.value.path == str(bin_path) and "--" not in str(folder.value)
    with pytest.raises(PickleRefusedError, match="allow_pickle=True") as file:
        conversion.convert(str(bin_path), str(tmp_path / "out"))
    assert "--" not in str(file.value)
    assert convert_mod.main([str(tmp_path / "hf"), "--out", str(tmp_path / "o")]) == 2
    assert "pass --allow-pickle if you trust it" in capsys.readouterr().err
    conversion.convert(str(tmp_path / "hf"), str(tmp_path / "out"), allow_pickle=True)
    _assert_matches(clip.load_dir(str(tmp_path / "out")), reference)


def test_openai_names_roundtrip(hf_model, reference, tmp_path):
    path = _write_openai_file(hf_model, str(tmp_path / "open_clip_model.safetensors"))
    convert_mod.main([path, "--out", str(tmp_path / "out"), "--name", "tiny"])
    loaded = clip.load_dir(str(tmp_path / "out"))
    meta = json.loads((tmp_path / "out" / "config.json").read_text())
    assert meta["source"]["format"] == "openai"
    assert not loaded.config.random_fixture
    _assert_matches(loaded, reference)


def test_openai_and_hf_give_identical_params(hf_model):
    sd = hf_state_dict(hf_model)
    a = state_dict_to_params(sd, CFG)
    b = state_dict_to_params(hf_to_openai_names(sd, CFG), CFG)
    for x, y in zip(jax.tree_util.tree_leaves(a), jax.tree_util.tree_leaves(b),
                    strict=True):
        np.testing.assert_array_equal(x, y)


def test_checkpoint_errors_name_the_key(hf_model, tmp_path):
    sd = hf_to_openai_names(hf_state_dict(hf_model), CFG)
    missing = dict(sd)
    del missing["transformer.resblocks.1.mlp.c_fc.bias"]
    with pytest.raises(CheckpointError, match=r"missing keys: transformer\.resblocks\.1\.mlp"
                                               r"\.c_fc\.bias \[256\]"):
        state_dict_to_params(missing, CFG)
    extra = {**sd, "visual.extra_head.weight": np.zeros((3, 4), np.float32)}
    with pytest.raises(CheckpointError,
                       match=r"unexpected keys: visual\.extra_head\.weight \[3, 4\]"):
        state_dict_to_params(extra, CFG)
    bad = {**sd, "visual.proj": np.zeros((64, 16), np.float32)}
    with pytest.raises(CheckpointError,
                       match=r"visual\.proj has shape \[64, 16\], expected \[64, 32\]"):
        state_dict_to_params(bad, CFG)
    with pytest.raises(CheckpointError, match="unrecognised CLIP checkpoint"):
        state_dict_to_params({"foo": np.zeros(1)}, CFG)
    # A file of another architecture, checked against a named config.
    path = _write_openai_file(hf_model, str(tmp_path / "m.safetensors"))
    with pytest.raises(CheckpointError, match=r"does not match ViT-B-32.*vision_width"):
        conversion.convert(path, str(tmp_path / "out"), name="ViT-B-32")
    # Known buffers are tolerated.
    state_dict_to_params({**sd, "attn_mask": np.zeros((77, 77), np.float32)}, CFG)


def _fake_hub(source_dir, calls):
    def fake_download(repo_id, filename, revision=None, **kwargs):
        calls.append((repo_id, filename, revision))
        path = os.path.join(source_dir, filename)
        if not os.path.exists(path):
            raise FileNotFoundError(f"{filename} not in fake repo {repo_id}")
        return path

    return fake_download


def test_load_downloads_converts_and_caches(hf_model, reference, tmp_path, monkeypatch):
    import huggingface_hub

    repo = tmp_path / "repo"
    repo.mkdir()
    _write_openai_file(hf_model, str(repo / "open_clip_model.safetensors"))
    calls = []
    monkeypatch.setattr(huggingface_hub, "hf_hub_download", _fake_hub(str(repo), calls))
    # A tiny architecture registered as a hub source, so that no 600 MB file is written.
    tiny = clip.get_config("tiny", random_fixture=False)
    entry = clip_config._Model(tiny, "someone/tiny-openai")
    monkeypatch.setitem(clip_config._MODELS, "tiny", entry)
    monkeypatch.setenv("RZJAX_CACHE_DIR", str(tmp_path / "cache"))
    loaded = clip.load("tiny")
    assert calls[0] == ("someone/tiny-openai", "open_clip_model.safetensors", None)
    target = tmp_path / "cache" / "clip" / "tiny--someone--tiny-openai--main--open_clip_model"
    assert (target / "params.safetensors").exists()
    _assert_matches(loaded, reference)
    assert loaded.tokenizer(["a photo"]).shape == (1, 77)
    calls.clear()
    assert not loaded.config.random_fixture and loaded.config.name == "tiny"
    again = clip.load("tiny")  # cached: no download
    assert calls == []
    _assert_matches(again, reference)


def test_download_failure_speaks_python_in_the_library_and_flags_in_the_cli(
        tmp_path, monkeypatch, capsys):
    def unavailable(*a, **k):
        raise conversion.HubUnavailableError("ConnectionError: no network")

    monkeypatch.setattr(conversion, "download", unavailable)
    with pytest.raises(conversion.DownloadFailedError) as err:
        conversion.convert("hf://owner/repo", str(tmp_path / "out"), revision="v2")
    e = err.value
    assert isinstance(e, OSError) and (e.repo_id, e.revision) == ("owner/repo", "v2")
    assert "filename=, revision=" in str(e) and "--" not in str(e)
    assert convert_mod.main(["hf://owner/repo", "--out", str(tmp_path / "o")]) == 1
    err_line = capsys.readouterr().err
    assert err_line.startswith("error: downloading open_clip_model.safetensors from "
                               "huggingface.co/owner/repo (revision main) failed: ")
    assert "--filename, --revision" in err_line and err_line.count("\n") == 1


def test_load_offline_error_names_the_command(tmp_path, monkeypatch):
    import huggingface_hub

    def offline(*args, **kwargs):
        raise OSError("We couldn't connect to 'https://huggingface.co'")

    monkeypatch.setattr(huggingface_hub, "hf_hub_download", offline)
    monkeypatch.delenv("HF_HUB_OFFLINE", raising=False)
    monkeypatch.setattr(conversion, "hub_unreachable", lambda *a: None)  # the probe answers
    with pytest.raises(clip.WeightsUnavailableError) as err:
        clip.load("ViT-B-16", cache_dir=str(tmp_path), revision="refs/pr/3")
    msg = str(err.value)
    assert len(msg.splitlines()) == 2 and msg.count("ViT-B-16--timm") == 2  # path + --out name
    assert "python -m rzjax.clip.convert hf://timm/vit_base_patch16_clip_224.openai" in msg
    assert "--revision refs/pr/3" in msg and "--name ViT-B-16" in msg
    target = tmp_path / ("ViT-B-16--timm--vit_base_patch16_clip_224.openai--refs_pr_3"
                         "--open_clip_model")
    assert str(target) in msg and "couldn't connect" in msg
    assert err.value.model == "ViT-B-16" and err.value.target == str(target)
    with pytest.raises(ValueError, match="the random-weight fixture is 'tiny-random'"):
        clip.load("tiny")
    with pytest.raises(ValueError, match="valid names"):
        clip.load("ViT-Q-99")


def test_cache_root_default(monkeypatch):
    monkeypatch.delenv("RZJAX_CACHE_DIR", raising=False)
    assert clip.cache_root() == os.path.join(os.path.expanduser("~"), ".cache", "rzjax", "clip")
    monkeypatch.setenv("RZJAX_CACHE_DIR", "/x")
    assert clip.cache_root() == "/x/clip"
    assert clip.cache_root("/y") == "/y"


def test_load_dir_rejects_corrupt_file(hf_model, tmp_path):
    from safetensors.numpy import load_file, save_file

    out = str(tmp_path / "out")
    conversion.convert(_write_openai_file(hf_model, str(tmp_path / "m.safetensors")), out,
                        name="tiny")
    flat = load_file(os.path.join(out, "params.safetensors"))
    flat["visual.proj"] = np.zeros((2, 2), np.float32)
    save_file(flat, os.path.join(out, "params.safetensors"))
    with pytest.raises(ValueError, match=r"visual\.proj has shape \[2, 2\]"):
        clip.load_dir(out)
    shutil.rmtree(out)
    with pytest.raises(FileNotFoundError, match="no converted"):
        clip.load_dir(out)


def _hub_reachable() -> bool:
    import socket

    try:
        socket.create_connection(("huggingface.co", 443), timeout=3).close()
        return True
    except OSError:
        return False


@pytest.mark.network
@pytest.mark.slow
def test_real_vit_b32_matches_transformers(tmp_path):
    """Real OpenAI weights: timm's OpenAI-named file through rzjax vs transformers' own copy."""
    if not _hub_reachable():
        pytest.skip("huggingface.co unreachable (offline); the download path is tested above "
                    "with a local fake hub")
    import torch
    from transformers import CLIPModel

    loaded = clip.load("ViT-B-32", cache_dir=str(tmp_path))
    ref = CLIPModel.from_pretrained("openai/clip-vit-base-patch32").eval()
    px = np.random.default_rng(0).normal(size=(2, 224, 224, 3)).astype(np.float32)
    tok = loaded.tokenizer(["a photo of a cat", "a diagram of a robot arm"])
    with torch.no_grad():
        out = ref(input_ids=torch.from_numpy(tok.astype(np.int64)),
                  pixel_values=torch.from_numpy(px.transpose(0, 3, 1, 2).copy()))
    cfg = loaded.config
    img = jax.jit(lambda p, x: clip.encode_image(p, x, cfg))(loaded.params, px)
    txt = jax.jit(lambda p, t: clip.encode_text(p, t, cfg))(loaded.params, jnp.asarray(tok))
    np.testing.assert_allclose(img, out.image_embeds.numpy(), atol=1e-4)
    np.testing.assert_allclose(txt, out.text_embeds.numpy(), atol=1e-4)
    assert abs(float(np.exp(loaded.params["logit_scale"])) - 100.0) < 1e-3
