"""Every file rzjax writes goes through the one atomic writer (rzjax.atomic): a link planted
under the file's name is replaced by the new file, and its target outside the folder stays as
it was. One test per writer, plus a scan of the sources for writes that bypass it."""

import functools
import os
import re
from pathlib import Path

import numpy as np
import pytest

from rzjax import atomic, plots, run_folder

PRECIOUS = b"precious data outside the run folder\n"
REPO = Path(__file__).resolve().parents[1]


@pytest.fixture
def plant(tmp_path):
    """plant(folder, name): a link folder/name -> a file outside holding PRECIOUS."""
    outside = tmp_path / "outside"
    outside.mkdir()
    made = []

    def _plant(folder, name, *, dangling=False):
        target = outside / f"{len(made)}_{name}"
        if not dangling:
            target.write_bytes(PRECIOUS)
        link = Path(folder) / name
        link.parent.mkdir(parents=True, exist_ok=True)
        link.symlink_to(target)
        made.append((link, target, dangling))
        return link

    yield _plant
    for link, target, dangling in made:  # every writer left the outside file untouched
        assert not link.is_symlink(), f"{link} is still a link: written through it?"
        assert link.is_file() and link.stat().st_size > 0, link
        if dangling:
            assert not target.exists(), f"{target} was created through the link {link}"
        else:
            assert target.read_bytes() == PRECIOUS, f"{target} changed through the link {link}"


ROWS = [{"step": 0.0, "eval/success_once": 0.0, "training/v_loss": 1.0},
        {"step": 10.0, "eval/success_once": 0.5, "training/v_loss": 0.5}]


def test_atomic_primitives(tmp_path, plant):
    plant(tmp_path, "a.txt")
    atomic.write_text(tmp_path / "a.txt", "new")
    plant(tmp_path, "b.bin")
    atomic.write_bytes(tmp_path / "b.bin", b"new")
    plant(tmp_path, "c.json")
    atomic.write_json(tmp_path / "c.json", {"a": 1})
    plant(tmp_path, "d.csv")
    with atomic.csv_writer(tmp_path / "d.csv") as w:
        w.writerow(["a", "b"])
    assert (tmp_path / "d.csv").read_bytes() == b"a,b\r\n"
    with pytest.raises(RuntimeError), atomic.csv_writer(tmp_path / "e.csv") as w:
        w.writerow(["x"])
        raise RuntimeError("cut")
    assert not (tmp_path / "e.csv").exists()
    assert not [p for p in os.listdir(tmp_path) if ".tmp" in p]


def test_plots(tmp_path, plant):
    plant(tmp_path, "learning_curves.png")
    plant(tmp_path, "training_dynamics.png")
    assert len(plots.plot_run(ROWS, str(tmp_path), "t")) == 2
    plant(tmp_path, "compare.png")
    plots.plot_compare({"dense": [ROWS]}, str(tmp_path / "compare.png"), "t")
    assert (tmp_path / "compare.png").read_bytes()[:4] == b"\x89PNG"


def test_run_folder_files(tmp_path, plant):
    from rzjax.callbacks import RunFolder
    from rzjax.experiment import ExperimentConfig, RunInfo, TrainResult
    from rzjax.tasks.point_mass import PointMass

    out = tmp_path / "run"
    start = run_folder.prepare(str(out), {"task": "point_mass", "ppo": {}}, resume=False,
                               overwrite=False)
    for name in ("metadata.json", "metrics.csv", "final.json", "learning_curves.png",
                 "training_dynamics.png", "compare_summary.json"):
        plant(out, name)
    config = ExperimentConfig(task="point_mass")
    rf = RunFolder(str(out), start)
    rf.on_start(RunInfo(config=config, env=PointMass(physics="euler"), reward_model="none",
                        network_factory=config.ppo.network_factory(), episode_length=50,
                        end_step=10))
    for row in ROWS:
        rf.on_eval(row)
    rf.on_end(TrainResult(None, None, ROWS, {"success_once": 0.5, "steps": 10.0}))
    atomic.write_json(str(out / "compare_summary.json"), {"dense": []})
    assert not start.claim.active  # released when the run ended


def test_checkpoint_folder_replaces_a_planted_link(tmp_path):
    from brax.training import checkpoint as brax_ckpt

    ckpt_dir = tmp_path / "checkpoints"
    ckpt_dir.mkdir()
    outside = tmp_path / "outside_dir"
    outside.mkdir()
    (outside / "keep.txt").write_bytes(PRECIOUS)
    (ckpt_dir / f"{10:012d}").symlink_to(outside, target_is_directory=True)
    path = run_folder.save_checkpoint(str(ckpt_dir), 10, *_tiny_params())
    assert not os.path.islink(path) and run_folder.checkpoint_complete(path)
    assert os.listdir(outside) == ["keep.txt"] and (outside / "keep.txt").read_bytes() == PRECIOUS
    brax_ckpt.load(path)  # the renamed folder loads
    assert sorted(os.listdir(ckpt_dir)) == [f"{10:012d}"]  # no staging folder left


def _tiny_params():
    import jax.numpy as jnp
    from brax.training import checkpoint as brax_ckpt
    from brax.training.acme import running_statistics, specs
    from brax.training.agents.ppo import networks as ppo_networks

    cfg = brax_ckpt.network_config(observation_size=3, action_size=2,
                                   normalize_observations=False,
                                   network_factory=functools.partial(
                                       ppo_networks.make_ppo_networks))
    norm = running_statistics.init_state(specs.Array((3,), jnp.float32))
    return (norm, {"w": jnp.ones(3)}, {"b": jnp.zeros(2)}), cfg


@pytest.mark.parametrize("name", ["clip.mp4", "clip.gif"])
def test_videos(tmp_path, plant, name):
    from rzjax.render.video import write_video

    plant(tmp_path, name)
    frames = np.zeros((3, 16, 16, 3), np.uint8)
    write_video(frames, tmp_path / name, fps=5)


def test_episode_store(tmp_path, plant):
    from rzjax.completion import episodes as es

    plant(tmp_path, "frames.npz")
    es.write_npz(tmp_path / "frames.npz", {"a": np.arange(3)})
    assert es.read_npz(tmp_path / "frames.npz")["a"].tolist() == [0, 1, 2]
    plant(tmp_path, "store.npz", dangling=True)
    es.write_store(tmp_path / "store.npz", {"t": {"fingerprint": "f", "rejected": [],
                                                   "episodes": []}})


def test_tokenizer_files(tmp_path, plant):
    from rzjax.clip import tokenizer as tok

    plant(tmp_path, "vocab.json")
    plant(tmp_path, "merges.txt")
    tok.write_vocab_files({"a": 0, "b": 1}, [("a", "b")], str(tmp_path))
    plant(tmp_path, "tokenizer.json")
    tok.Tokenizer.bytes_only().save(str(tmp_path / "tokenizer.json"))


def test_converted_clip_folder(tmp_path, plant):
    import jax

    from rzjax import clip
    from rzjax.clip import io as clip_io
    from rzjax.clip.model import init_params

    config = clip.get_config("tiny")
    params = jax.tree_util.tree_map(np.asarray, init_params(config, jax.random.PRNGKey(0)))
    out = tmp_path / "model"
    src = tmp_path / "src"
    src.mkdir()
    (src / "vocab.json").write_text('{"a": 0}')
    (src / "merges.txt").write_text("#version: 0.2\n")
    for name in ("params.safetensors", "config.json", "vocab.json", "merges.txt"):
        plant(out, name)
    clip_io.save_converted(str(out), params, config, tokenizer_dir=str(src))
    assert clip_io.load_converted(str(out))[1] == config


def test_clip_cache_entry_replaces_a_planted_link(tmp_path, monkeypatch):
    from safetensors.numpy import save_file

    from rzjax import clip
    from rzjax.clip import config as clip_config
    from rzjax.clip import conversion as convert_lib
    from rzjax.clip import hub
    from rzjax.clip.checkpoint import expected_keys

    tiny = clip.get_config("tiny")
    rng = np.random.default_rng(0)
    sd = {k: (0.05 * rng.normal(size=s)).astype(np.float32)
          for k, s in expected_keys(tiny, "openai").items()}
    sd["logit_scale"] = np.asarray(2.0, np.float32)
    src = tmp_path / "download.safetensors"
    save_file(sd, str(src))
    monkeypatch.setattr(hub, "model", lambda name: clip_config._Model(tiny, "owner/repo"))
    monkeypatch.setattr(convert_lib, "download", lambda *a, **k: str(src))
    root = tmp_path / "cache"
    target = root / hub.cache_key("x", "owner/repo", "open_clip_model.safetensors", None)
    target.parent.mkdir(parents=True)
    elsewhere = tmp_path / "elsewhere"
    target.symlink_to(elsewhere, target_is_directory=True)  # dangling: not a converted copy
    loaded = hub.load("x", cache_dir=str(root))
    assert loaded.config.name == "tiny" and target.is_dir() and not target.is_symlink()
    assert not elsewhere.exists()


def test_robot_model_cache(tmp_path, plant, monkeypatch):
    from rzjax.tasks import cache

    monkeypatch.setenv("RZJAX_CACHE_DIR", str(tmp_path / "cache"))
    plant(tmp_path / "cache" / "robots", "panda_x.xml", dangling=True)
    assert cache.cached_xml("panda_x", lambda: "<mujoco/>") == "<mujoco/>"


# --- no write bypasses rzjax.atomic -------------------------------------------------------

# Raw writes that replace nothing atomically (open for writing, pathlib's writers, json.dump).
RAW = re.compile(r"""open\([^)]*["'][wax]b?\+?["']|(?<!atomic)\.write_(text|bytes)\("""
                 r"""|json\.dump\(""")
# Library savers that take a file name: the name must be the atomic writer's temp file.
SAVERS = re.compile(r"savefig\(|savez(_compressed)?\(|save_file\(|VideoWriter\(|copyfile\(|"
                    r"\.save\(")
# Writers that cannot be atomic file by file, and why (each is tested above or documented).
EXEMPT = {
    ("rzjax/run_folder.py", "brax_ckpt.save(staging"),  # a whole staging folder, renamed
}


def test_no_source_writes_a_file_around_the_atomic_writer():
    for raw in ('with open(path, "w") as f:', "p.write_text(text)", "json.dump(obj, f)"):
        assert RAW.search(raw), raw  # the scan sees the writes it is there to catch
    assert SAVERS.search("fig.savefig(path)") and not RAW.search("atomic.write_text(p, t)")
    offenders = []
    for root in ("rzjax", "tasks", "bench"):
        for path in sorted((REPO / root).rglob("*.py")):
            rel = path.relative_to(REPO).as_posix()
            if rel == "rzjax/atomic.py":
                continue
            for n, line in enumerate(path.read_text().splitlines(), 1):
                code = line.split("#", 1)[0]
                if any(rel == f and snippet in code for f, snippet in EXEMPT):
                    continue
                if RAW.search(code) or (SAVERS.search(code) and "tmp" not in code):
                    offenders.append(f"{rel}:{n}: {line.strip()}")
    assert offenders == [], "\n".join(offenders)


def test_csv_rows_are_written_whole_or_not_at_all(tmp_path):
    path = tmp_path / "rows.csv"
    atomic.write_rows(path, [{"a": 1}, {"a": 2, "b": 3}], ["a", "b"])
    whole = b"a,b\r\n1,\r\n2,3\r\n"  # csv.DictWriter's own lines; a missing key left empty
    assert path.read_bytes() == whole
    with pytest.raises(ValueError):  # a key outside the header: nothing written
        atomic.write_rows(path, [{"a": 1, "c": 2}], ["a", "b"])
    assert path.read_bytes() == whole and os.listdir(tmp_path) == ["rows.csv"]
