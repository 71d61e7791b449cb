"""Bad inputs get one clear error: conversion, the convert CLI, CLIP entry points, render sizes."""

import json
import os
import subprocess
import sys
import textwrap
import warnings
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import rzjax.clip as clip
from rzjax import cli, errors, quiet_imports
from rzjax.clip import conversion
from rzjax.clip import convert as convert_mod
from rzjax.clip import io as clip_io
from rzjax.clip import tokenizer as tok_mod
from rzjax.clip.checkpoint import expected_keys

CFG = clip.get_config("tiny")
REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def _openai_state_dict(seed: int = 0) -> dict[str, np.ndarray]:
    """A random OpenAI-named state dict of the tiny architecture (no torch needed)."""
    rng = np.random.default_rng(seed)
    sd = {k: (0.05 * rng.normal(size=shape)).astype(np.float32)
          for k, shape in expected_keys(CFG, "openai").items()}
    sd["logit_scale"] = np.asarray(np.log(1 / 0.07), np.float32)
    return sd


def _write(sd, path) -> str:
    from safetensors.numpy import save_file

    save_file(sd, str(path))
    return str(path)


def _no_bundled_vocab(monkeypatch):
    """Pretend open-clip-torch (which ships the BPE vocabulary) is not installed."""
    monkeypatch.setattr(tok_mod, "find_bpe_gz", lambda: None)
    monkeypatch.setattr(clip_io, "find_bpe_gz", lambda: None)


# --- conversion ------------------------------------------------------------------------------

@pytest.mark.parametrize("bad", [np.nan, np.inf])
def test_convert_rejects_non_finite_tensor(tmp_path, bad):
    sd = _openai_state_dict()
    sd["visual.proj"][3, 1] = bad
    path = _write(sd, tmp_path / "m.safetensors")
    kind = "1 NaN and 0 inf" if np.isnan(bad) else "0 NaN and 1 inf"
    with pytest.raises(ValueError, match=f"tensor 'visual.proj' holds {kind} values"):
        conversion.convert(path, str(tmp_path / "out"))
    assert not (tmp_path / "out" / "params.safetensors").exists()


def test_convert_tolerates_inf_in_ignored_attn_mask(tmp_path):
    sd = _openai_state_dict()
    sd["attn_mask"] = np.triu(np.full((77, 77), -np.inf, np.float32), 1)  # OpenAI's buffer
    conversion.convert(_write(sd, tmp_path / "m.safetensors"), str(tmp_path / "out"))
    assert clip_io.is_converted(str(tmp_path / "out"))


def test_load_dir_rejects_nan_in_converted_file(tmp_path):
    from safetensors.numpy import load_file, save_file

    out = conversion.convert(_write(_openai_state_dict(), tmp_path / "m.safetensors"),
                              str(tmp_path / "out"))
    flat = load_file(os.path.join(out, "params.safetensors"))
    flat["text.token_emb"][0, 0] = np.nan
    save_file(flat, os.path.join(out, "params.safetensors"))
    with pytest.raises(ValueError, match="tensor 'text.token_emb' holds 1 NaN"):
        clip.load_dir(out)


def test_empty_and_corrupt_safetensors_are_named(tmp_path):
    empty = tmp_path / "empty.safetensors"
    empty.write_bytes(b"")
    with pytest.raises(ValueError, match=r"is empty \(0 bytes\)") as err:
        conversion.convert(str(empty), str(tmp_path / "out"))
    assert "torch" not in str(err.value)
    junk = tmp_path / "junk.safetensors"
    junk.write_bytes(b"this is not a safetensors file at all" * 4)
    with pytest.raises(ValueError, match="is corrupt or truncated") as err:
        conversion.convert(str(junk), str(tmp_path / "out"))
    assert "torch" not in str(err.value)
    good = _write(_openai_state_dict(), tmp_path / "good.safetensors")
    cut = tmp_path / "cut.safetensors"
    cut.write_bytes(Path(good).read_bytes()[:-100])  # an interrupted download
    with pytest.raises(ValueError, match="is corrupt or truncated"):
        conversion.convert(str(cut), str(tmp_path / "out"))


def test_converted_folder_carries_its_tokenizer(tmp_path):
    if tok_mod.find_bpe_gz() is None:
        pytest.skip("needs open-clip-torch's vocabulary file (pip install --no-deps)")
    src = tmp_path / "src"
    src.mkdir()  # a source folder with weights only, no tokenizer files
    _write(_openai_state_dict(), src / "open_clip_model.safetensors")
    out = conversion.convert(str(src), str(tmp_path / "out"))
    assert (tmp_path / "out" / tok_mod.BPE_GZ_NAME).exists()
    assert json.loads((tmp_path / "out" / "config.json").read_text())["tokenizer"] == (
        tok_mod.BPE_GZ_NAME)
    # The folder loads on a base install (no open_clip): it no longer needs the bundled file.
    with pytest.MonkeyPatch.context() as mp:
        _no_bundled_vocab(mp)
        loaded = clip.load_dir(out)
    assert loaded.tokenizer.source.endswith(os.path.join("out", tok_mod.BPE_GZ_NAME))


def test_folder_without_tokenizer_warns_and_load_says_what_is_missing(tmp_path, monkeypatch):
    _no_bundled_vocab(monkeypatch)
    path = _write(_openai_state_dict(), tmp_path / "m.safetensors")
    with pytest.warns(clip_io.MissingTokenizerWarning, match="has no tokenizer files"):
        out = conversion.convert(path, str(tmp_path / "out"))
    with pytest.raises(FileNotFoundError,
                       match=r"has no tokenizer files.*pip install --no-deps open-clip-torch"):
        clip.load_dir(out)


# --- the convert CLI -------------------------------------------------------------------------

def _cli(capsys, *argv) -> tuple[int, str, str]:
    code = convert_mod.main(list(argv))
    cap = capsys.readouterr()
    return code, cap.out, cap.err


def test_convert_cli_errors_are_one_line(tmp_path, capsys):
    empty = tmp_path / "e.safetensors"
    empty.write_bytes(b"")
    cases = [
        ((str(tmp_path / "missing"), "--out", str(tmp_path / "o")), "checkpoint not found"),
        ((str(empty), "--out", str(tmp_path / "o")), "is empty"),
    ]
    nan = _openai_state_dict()
    nan["ln_final.bias"][0] = np.nan
    cases.append(((_write(nan, tmp_path / "n.safetensors"), "--out", str(tmp_path / "o")),
                  "tensor 'ln_final.bias' holds 1 NaN"))
    for argv, needle in cases:
        code, out, err = _cli(capsys, *argv)
        assert code == 1, argv
        assert err.startswith("error: ") and err.count("\n") == 1, err
        assert needle in err and "Traceback" not in err
    # bad usage reads like a bad flag: PROG: error: ... (see --help), exit 2
    code, out, err = _cli(capsys, str(empty), "--out", str(empty))
    assert code == 2 and err == (f"python -m rzjax.clip.convert: error: --out {empty} is a "
                                 "file; pass a folder path (see --help)\n"), err


def test_convert_cli_warns_in_one_line_without_tokenizer(tmp_path, capsys, monkeypatch):
    _no_bundled_vocab(monkeypatch)
    path = _write(_openai_state_dict(), tmp_path / "m.safetensors")
    code, out, err = _cli(capsys, path, "--out", str(tmp_path / "o"))
    assert code == 0
    assert err.startswith("warning: ") and err.count("\n") == 1 and "open-clip-torch" in err
    assert "NO tokenizer files" in out


def test_convert_cli_subprocess_debug_shows_traceback(tmp_path):
    empty = tmp_path / "e.safetensors"
    empty.write_bytes(b"")
    cmd = [sys.executable, "-m", "rzjax.clip.convert", str(empty), "--out", str(tmp_path / "o")]
    env = {k: v for k, v in os.environ.items() if k != cli.DEBUG_ENV}
    plain = subprocess.run(cmd, capture_output=True, text=True, env=env, cwd=REPO)
    assert plain.returncode == 1
    assert plain.stderr.startswith("error: ") and plain.stderr.count("\n") == 1, plain.stderr
    debug = subprocess.run(cmd, capture_output=True, text=True,
                           env={**env, cli.DEBUG_ENV: "1"}, cwd=REPO)
    assert debug.returncode != 0 and "Traceback" in debug.stderr and "is empty" in debug.stderr


def test_run_main_contract(capsys, monkeypatch):
    monkeypatch.delenv(cli.DEBUG_ENV, raising=False)

    def main(argv):
        kind = argv[0]
        if kind == "value":
            raise ValueError("bad --x 3\n  use --x 1")
        if kind == "bug":
            raise RuntimeError("a bug")
        if kind == "int":
            raise KeyboardInterrupt
        if kind == "user":
            raise errors.UserError("named problem; the fix")
        if kind == "usage":
            raise errors.UsageError("--x 0 must be >= 1")
        return 7

    assert cli.run_main(main, ["ok"]) == 7
    assert cli.run_main(main, ["value"]) == 1
    assert capsys.readouterr().err == "error: bad --x 3 use --x 1\n"
    assert cli.run_main(main, ["user"]) == 1
    assert capsys.readouterr().err == "error: named problem; the fix\n"
    assert cli.run_main(main, ["user"], prog="tool") == 1
    assert capsys.readouterr().err == "error: named problem; the fix\n"
    assert cli.run_main(main, ["usage"], prog="tool") == 2  # like argparse's own errors
    assert capsys.readouterr().err == "tool: error: --x 0 must be >= 1 (see --help)\n"
    with pytest.raises(ValueError):  # a command line may count fewer errors as the user's
        cli.run_main(main, ["value"], errors=(errors.UserError,))
    assert cli.run_main(main, ["int"], on_interrupt=lambda: "last checkpoint: R/5") == 130
    assert capsys.readouterr().err == "interrupted: last checkpoint: R/5\n"
    with pytest.raises(RuntimeError):  # not a user error: keeps its traceback
        cli.run_main(main, ["bug"])
    with pytest.raises(ValueError):
        cli.run_main(main, ["value", "--debug"])
    monkeypatch.setenv(cli.DEBUG_ENV, "1")
    with pytest.raises(KeyboardInterrupt):
        cli.run_main(main, ["int"])
    assert issubclass(clip.WeightsUnavailableError, errors.UserError)


def test_one_line_parser_has_debug_and_one_line_errors(capsys):
    parser = cli.OneLineParser(prog="tool")
    parser.add_argument("--n", type=int, default=1)
    assert parser.parse_args(["--debug"]).debug and not parser.parse_args([]).debug
    with pytest.raises(SystemExit) as e:
        parser.parse_args(["--n", "x"])
    assert e.value.code == 2
    err = capsys.readouterr().err
    assert err == "tool: error: argument --n: invalid int value: 'x' (see --help)\n"


# --- CLIP entry points -----------------------------------------------------------------------

def test_float_frames_outside_unit_range_are_rejected():
    frames = np.random.default_rng(0).integers(0, 256, (2, 40, 40, 3)).astype(np.uint8)
    ok = np.asarray(clip.preprocess(frames, CFG))
    np.testing.assert_allclose(clip.preprocess(frames / 255.0, CFG), ok, atol=2e-2)
    for bad in (frames.astype(np.float32), jnp.asarray(frames, jnp.float32)):  # 0..255 floats
        with pytest.raises(ValueError, match=r"must lie in \[0, 1\].*divide by 255"):
            clip.preprocess(bad, CFG)
    with pytest.raises(ValueError, match=r"must lie in \[0, 1\]"):
        clip.preprocess(frames / 255.0 - 0.5, CFG)
    with pytest.raises(ValueError, match="NaN or inf"):
        clip.preprocess(np.full((1, 32, 32, 3), np.nan, np.float32), CFG)
    # Under jit/vmap the values are unknown: the check is skipped, tracing still works.
    traced = jax.jit(lambda f: clip.preprocess(f, CFG))(frames.astype(np.float32))
    assert traced.shape == (2, 32, 32, 3)
    assert jax.vmap(lambda f: clip.preprocess(f, CFG))(frames[:, None] / 255.0).shape == (
        2, 1, 32, 32, 3)


def test_empty_batches_are_value_errors():
    params = clip.tiny_random().params
    with pytest.raises(ValueError, match=r"empty batch \(0 frames\)"):
        clip.embed_frames(params, np.zeros((0, 32, 32, 3), np.uint8), CFG)
    with pytest.raises(ValueError, match=r"empty batch \(0 texts\)"):
        clip.encode_text(params, np.zeros((0, 77), np.int32), CFG)
    with pytest.raises(ValueError, match=r"empty batch \(0 images\)"):
        clip.encode_image(params, np.zeros((0, 32, 32, 3), np.float32), CFG)
    with pytest.raises(ValueError, match="empty list of texts"):
        tok_mod.Tokenizer.bytes_only()([])


def test_token_ids_outside_vocabulary_are_rejected():
    params = clip.tiny_random().params
    tokens = np.zeros((2, 77), np.int32)
    tokens[:, 0], tokens[:, 1] = 49406, 49407
    fine = np.asarray(clip.encode_text(params, tokens, CFG))
    assert np.isfinite(fine).all()
    for bad_id in (CFG.vocab_size, 10**6, -1):
        bad = tokens.copy()
        bad[1, 2] = bad_id
        for arr in (bad, jnp.asarray(bad)):
            with pytest.raises(ValueError, match=rf"\[0, {CFG.vocab_size}\)"):
                clip.encode_text(params, arr, CFG)
    # Traced ids cannot be checked; jit keeps working.
    out = jax.jit(lambda p, t: clip.encode_text(p, t, CFG))(params, tokens)
    np.testing.assert_allclose(out, fine, atol=1e-5)


def test_embedder_checks_ids_before_jit():
    from rzjax.reward import ClipEmbedder

    small = clip.get_config("tiny", vocab_size=1000)  # SOT (49406) is outside this vocabulary
    params = clip.init_params(small, jax.random.PRNGKey(0))
    emb = ClipEmbedder(clip.LoadedCLIP(params, small, tok_mod.Tokenizer.bytes_only()))
    with pytest.raises(ValueError, match=r"\[0, 1000\)"):
        emb.embed_text(["a cube"])


def test_long_goal_warns_that_it_was_truncated():
    tok = tok_mod.Tokenizer.bytes_only()  # one token per character: lengths are predictable
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        tok(["x" * 75])  # exactly fits: no warning
    with pytest.warns(UserWarning, match="has 120 tokens.*truncated to the first 75"):
        out = tok(["y" * 120])
    assert out[0, 76] == tok_mod.EOT_ID and (out[0, 1:76] != 0).all()


# --- render sizes ----------------------------------------------------------------------------

def test_reward_resolution_limit_is_up_front():
    from rzjax.reward.config import MAX_RESOLUTION, RewardZeroConfig

    assert RewardZeroConfig(resolution=MAX_RESOLUTION).resolution == MAX_RESOLUTION
    with pytest.raises(ValueError, match=rf"resolution=10000: must be None or an int in \[8, "
                                         rf"{MAX_RESOLUTION}\] \(rzjax.reward.config.MAX_RES"):
        RewardZeroConfig(resolution=10000)
    with pytest.raises(ValueError, match="must be None or an int"):
        RewardZeroConfig(resolution=True)


def test_toy_render_fn_rejects_huge_sizes_before_tracing():
    from rzjax.render import MAX_RESOLUTION
    from rzjax.tasks.point_mass import PointMass

    env = PointMass()
    with pytest.raises(ValueError, match=f"exceeds the limit of {MAX_RESOLUTION}"):
        env.render_fn(10000, 10000)
    assert callable(env.render_fn(16, 16))


# --- mujoco.mjx's warp notices ---------------------------------------------------------------

def test_filtered_stdout_drops_only_the_warp_notices(capsys):
    with quiet_imports.filtered_stdout(quiet_imports.WARP_NOTICES):
        print("Failed to import warp: No module named 'warp'")
        print("Failed to import mujoco_warp: No module named 'warp'")
        print("a real message")
        with pytest.warns(UserWarning, match="a real warning"):
            warnings.warn("a real warning", stacklevel=1)
    assert capsys.readouterr().out == "a real message\n"


def test_import_has_no_side_effects():
    """Importing rzjax (library, tasks, CLI modules) neither hooks imports, patches jax nor
    starts JAX's backends (XLA would read its flags then, and a GPU be claimed); handing the
    reward to Brax's trainer (ppo_kwargs) restores device_put_replicated."""
    code = textwrap.dedent("""
        import sys, jax
        from jax._src import xla_bridge
        patched = hasattr(jax, "device_put_replicated")
        import rzjax, rzjax.train, rzjax.train_cli, rzjax.reward, rzjax.tasks, rzjax.callbacks
        import rzjax.evaluate, rzjax.rollout, rzjax.videos
        ours = [f for f in sys.meta_path if type(f).__module__.startswith("rzjax")]
        assert not ours, ours
        assert hasattr(jax, "device_put_replicated") == patched
        assert not xla_bridge.backends_are_initialized()
        print("imported")
        from rzjax.reward import RewardZero, RewardZeroConfig
        from rzjax.tasks.point_mass import PointMass
        rz = RewardZero.create(PointMass(), config=RewardZeroConfig(potential="oracle"))
        rz.ppo_kwargs(PointMass())  # where Brax's ppo.train is next: it needs the shim
        assert hasattr(jax, "device_put_replicated")
    """)
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         cwd=REPO, check=True)
    assert "imported" in out.stdout


def test_command_line_prints_no_warp_notice(tmp_path):
    """The CLI quiets mujoco.mjx's optional-backend notices (rzjax.cli.run_main) before brax
    loads; this run builds the env (importing mujoco.mjx) and stops at the run folder it
    cannot claim (a link planted under the claim file's name)."""
    run = tmp_path / "point_mass_dense_seed0"
    run.mkdir()
    (run / ".rzjax-claim").symlink_to(tmp_path / "elsewhere")
    cmd = [sys.executable, "-m", "rzjax.train", "--task", "point_mass", "--reward", "dense",
           "--out", str(tmp_path)]
    out = subprocess.run(cmd, capture_output=True, text=True, cwd=REPO)
    both = out.stdout + out.stderr
    assert out.returncode == 1 and "is a link; remove it" in out.stderr, both
    assert not (tmp_path / "elsewhere").exists()
    assert "Failed to import warp" not in both and "mujoco_warp" not in both, both
