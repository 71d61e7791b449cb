"""What a plain `pip install -e .` (no test extra) must do: import, and load ViT-B-32 offline
from a hub cache laid out like timm/vit_base_patch32_clip_224.openai with the same tokenizer ids
as tokenizers 0.2x gives.

Needs only the base install and pytest. CI also runs this file alone in a second virtual
environment that holds nothing else (no torch, transformers or open-clip-torch, so tokenizers
resolves freely), so a release of a base dependency that breaks the README's first command fails
CI. The weights are random, written under the real file name and OpenAI key names; the tokenizer
files and ids come from tests/data/clip_tokenizer (made by tests/make_clip_tokenizer_fixture.py).
"""

from __future__ import annotations

import importlib
import json
import os
import pkgutil
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

from rzjax.clip.checkpoint import expected_keys
from rzjax.clip.config import get_config
from rzjax.clip.tokenizer import EOT_ID, SOT_ID, Tokenizer, write_vocab_files

DATA = Path(__file__).resolve().parent / "data" / "clip_tokenizer"
REPO = "timm/vit_base_patch32_clip_224.openai"
COMMIT = "0123456789abcdef0123456789abcdef01234567"
# Shapes of the real open_clip_model.safetensors (OpenAI names), a check on expected_keys.
REAL_SHAPES = {
    "visual.conv1.weight": (768, 3, 32, 32), "visual.positional_embedding": (50, 768),
    "visual.proj": (768, 512), "token_embedding.weight": (49408, 512),
    "positional_embedding": (77, 512), "text_projection": (512, 512), "logit_scale": (),
    "visual.transformer.resblocks.11.attn.in_proj_weight": (2304, 768),
    "transformer.resblocks.11.mlp.c_fc.weight": (2048, 512),
}
OPEN_CLIP_CONFIG = {
    "model_cfg": {
        "embed_dim": 512, "quick_gelu": True,
        "vision_cfg": {"image_size": 224, "layers": 12, "width": 768, "patch_size": 32},
        "text_cfg": {"context_length": 77, "vocab_size": 49408, "width": 512, "heads": 8,
                     "layers": 12},
    },
    "preprocess_cfg": {"mean": [0.48145466, 0.4578275, 0.40821073],
                       "std": [0.26862954, 0.26130258, 0.27577711]},
}
TIMM_CONFIG = {"architecture": "vit_base_patch32_clip_224", "num_classes": 512,
               "num_features": 768, "global_pool": "token",
               "pretrained_cfg": {"tag": "openai", "input_size": [3, 224, 224]}}


@pytest.fixture(scope="module")
def expected():
    """(texts, int32[N, 77] ids) that tokenizers 0.2x gives with CLIP's vocabulary."""
    data = json.loads((DATA / "expected_ids.json").read_text(encoding="utf-8"))
    rows = np.zeros((len(data["ids"]), 77), np.int32)
    for row, ids in zip(rows, data["ids"], strict=True):
        row[: len(ids)] = ids
    return data["texts"], rows


def _tokenize(tok: Tokenizer, texts) -> np.ndarray:
    with pytest.warns(UserWarning, match="truncated"):  # two of the texts are too long
        return tok(texts)


def test_every_module_imports():
    import rzjax.tasks  # a package of its own folder (tasks/), so walked on its own

    names = [m.name for pkg in (rzjax, rzjax.tasks)
             for m in pkgutil.walk_packages(pkg.__path__, pkg.__name__ + ".")
             if not m.name.endswith("__main__")]
    assert {"rzjax.train", "rzjax.clip.hub", "rzjax.tasks.push_cube"} <= set(names)
    for name in names:
        importlib.import_module(name)


def test_tokenizer_files_give_the_committed_ids(expected, tmp_path):
    texts, rows = expected
    from_json = Tokenizer.from_tokenizer_json(str(DATA / "tokenizer.json"))
    np.testing.assert_array_equal(_tokenize(from_json, texts), rows)
    model = json.loads((DATA / "tokenizer.json").read_text(encoding="utf-8"))["model"]
    write_vocab_files(model["vocab"], [tuple(m) for m in model["merges"]], str(tmp_path))
    from_files = Tokenizer.from_files(str(tmp_path / "vocab.json"), str(tmp_path / "merges.txt"))
    np.testing.assert_array_equal(_tokenize(from_files, texts), rows)
    from_files.save(str(tmp_path / "saved.json"))
    saved = Tokenizer.from_tokenizer_json(str(tmp_path / "saved.json"))
    np.testing.assert_array_equal(_tokenize(saved, texts), rows)
    # A file's own padding and truncation never apply: SOT/EOT, 77 and the cut are ours.
    spec = json.loads((DATA / "tokenizer.json").read_text(encoding="utf-8"))
    spec["truncation"] = {"direction": "Right", "max_length": 5, "strategy": "LongestFirst",
                          "stride": 0}
    spec["padding"] = {"strategy": {"Fixed": 77}, "direction": "Right", "pad_to_multiple_of": None,
                       "pad_id": EOT_ID, "pad_type_id": 0, "pad_token": "<|endoftext|>"}
    (tmp_path / "padded.json").write_text(json.dumps(spec), encoding="utf-8")
    padded = Tokenizer.from_tokenizer_json(str(tmp_path / "padded.json"))
    np.testing.assert_array_equal(_tokenize(padded, texts), rows)
    # The layout tokenizers < 0.20 wrote (as in the hub repos): merges as "a b", fewer fields.
    (tmp_path / "legacy.json").write_text(_legacy_tokenizer_json(), encoding="utf-8")
    legacy = Tokenizer.from_tokenizer_json(str(tmp_path / "legacy.json"))
    np.testing.assert_array_equal(_tokenize(legacy, texts), rows)
    spec["normalizer"]["normalizers"][0] = {"type": "NoSuchNormalizer"}
    (tmp_path / "bad.json").write_text(json.dumps(spec), encoding="utf-8")
    with pytest.raises(ValueError, match=r"bad\.json.*tokenizers \d"):
        Tokenizer.from_tokenizer_json(str(tmp_path / "bad.json"))
    # The vocabulary-free fallback (rzjax.clip.tiny_random without open-clip-torch).
    assert Tokenizer.bytes_only()(["ab"])[0, :4].tolist() == [SOT_ID, 64, 256 + 65, EOT_ID]


def _legacy_tokenizer_json() -> str:
    """The committed tokenizer.json as older tokenizers wrote it, like the files in the hub repos:
    merges as "a b" strings, without the fields added since (defaults give the same behaviour)."""
    spec = json.loads((DATA / "tokenizer.json").read_text(encoding="utf-8"))
    spec["model"]["merges"] = [" ".join(m) for m in spec["model"]["merges"]]
    for newer in ("byte_fallback", "ignore_merges"):
        del spec["model"][newer]
    del spec["pre_tokenizer"]["pretokenizers"][1]["use_regex"]
    del spec["decoder"]["use_regex"]
    return json.dumps(spec, ensure_ascii=False, indent=2)


def _timm_hub_cache(root: Path) -> dict:
    """A hub cache holding what `rzjax.clip.load("ViT-B-32")` downloads from the timm repo."""
    from safetensors.numpy import save_file

    repo = root / ("models--" + REPO.replace("/", "--"))
    snap = repo / "snapshots" / COMMIT
    snap.mkdir(parents=True)
    (repo / "refs").mkdir()
    (repo / "refs" / "main").write_text(COMMIT)
    shapes = expected_keys(get_config("ViT-B-32"), "openai")
    assert {k: shapes[k] for k in REAL_SHAPES} == REAL_SHAPES
    rng = np.random.default_rng(0)
    weights = {k: (0.02 * rng.standard_normal(s, dtype=np.float32)) for k, s in shapes.items()}
    weights["logit_scale"] = np.array(np.log(100.0), np.float32)
    save_file(weights, str(snap / "open_clip_model.safetensors"))
    (snap / "open_clip_config.json").write_text(json.dumps(OPEN_CLIP_CONFIG))
    (snap / "config.json").write_text(json.dumps(TIMM_CONFIG))
    (snap / "tokenizer.json").write_text(_legacy_tokenizer_json(), encoding="utf-8")
    model = json.loads((DATA / "tokenizer.json").read_text(encoding="utf-8"))["model"]
    write_vocab_files(model["vocab"], [tuple(m) for m in model["merges"]], str(snap))
    return {"logit_scale": float(weights["logit_scale"]),
            "sot_embedding": weights["token_embedding.weight"][SOT_ID].tolist()}


LOAD_SCRIPT = textwrap.dedent("""
    import json, sys, warnings
    import numpy as np
    import rzjax.clip as clip

    try:
        loaded = clip.load("ViT-B-32")
    except clip.WeightsUnavailableError as e:
        print(json.dumps({"error": str(e)}))
        sys.exit(0)
    texts = json.loads(sys.argv[1])
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the long texts are truncated on purpose
        rows = loaded.tokenizer(texts)
    p = loaded.params
    print(json.dumps({
        "config": loaded.config.to_dict(), "tokenizer": loaded.tokenizer.source,
        "rows": rows.tolist(), "logit_scale": float(p["logit_scale"]),
        "sot_embedding": np.asarray(p["text"]["token_emb"][49406]).tolist(),
    }))
""")


def _load_offline(hub_cache: Path, tmp_path: Path, texts) -> dict:
    """`clip.load("ViT-B-32")` in a fresh process: offline, hub cache and rzjax cache set."""
    env = {**os.environ, "HF_HUB_CACHE": str(hub_cache), "HF_HUB_OFFLINE": "1",
           "RZJAX_CACHE_DIR": str(tmp_path / "rzjax-cache")}
    env.pop("HF_TOKEN", None)
    out = subprocess.run([sys.executable, "-c", LOAD_SCRIPT, json.dumps(texts)], env=env,
                         capture_output=True, text=True, timeout=600, cwd=tmp_path)
    assert out.returncode == 0, out.stderr[-4000:]
    return json.loads(out.stdout.strip().splitlines()[-1])


def test_vit_b32_loads_offline_from_a_timm_hub_cache(expected, tmp_path):
    texts, rows = expected
    written = _timm_hub_cache(tmp_path / "hub")
    got = _load_offline(tmp_path / "hub", tmp_path, texts)
    assert "error" not in got, got.get("error")
    assert got["config"]["name"] == "ViT-B-32" and got["config"]["activation"] == "quick_gelu"
    assert got["config"]["vocab_size"] == 49408 and got["config"]["embed_dim"] == 512
    assert got["tokenizer"].endswith("tokenizer.json")  # the hub file, not a bundled vocabulary
    np.testing.assert_array_equal(np.array(got["rows"], np.int32), rows)
    assert got["logit_scale"] == pytest.approx(written["logit_scale"])
    np.testing.assert_allclose(got["sot_embedding"], written["sot_embedding"], rtol=1e-6)


def test_missing_weights_offline_names_the_fetch_command(tmp_path):
    (tmp_path / "empty-hub").mkdir()
    msg = _load_offline(tmp_path / "empty-hub", tmp_path, [])["error"]
    folder = "ViT-B-32--timm--vit_base_patch32_clip_224.openai--main--open_clip_model"
    assert (f"python -m rzjax.clip.convert hf://{REPO} --filename open_clip_model.safetensors "
            f"--name ViT-B-32 --out {folder}") in msg, msg
    assert f"not converted in {tmp_path / 'rzjax-cache' / 'clip' / folder} " in msg, msg
    assert "HF_HUB_OFFLINE is set" in msg and len(msg.splitlines()) == 2, msg
