"""The stored paper-episode file: round trip; clear errors when it is missing or stale (fast)."""

import numpy as np
import pytest

from rzjax.completion import BenchConfig
from rzjax.completion import episodes as store
from rzjax.completion.episodes import TaskHandle, paper_fingerprint


def entry(fingerprint, seeds=(0,), k=4):
    eps = []
    for s in seeds:
        eps.append(
            dict(
                seed=s,
                success=True,
                success_step=10 + s,
                stages=np.array([0.0, 0.33, 0.66, 1.0]),
                progress=np.linspace(0, 1, k).astype(np.float32),
                steps=np.arange(k, dtype=np.float32),
                reached=np.ones(k, bool),
                trace=np.linspace(0, 1, 11).astype(np.float32),
                states={"qpos": np.full((k, 3), float(s), np.float32)},
            )
        )
    return dict(fingerprint=fingerprint, rejected=[7], episodes=eps)


def test_round_trip_and_partial_rewrite(tmp_path):
    path = tmp_path / "paper_episodes.npz"
    store.write_store(path, {"a": entry("fa", seeds=(0, 2)), "b": entry("fb")})
    got = store.read_store(path, "a", "fa")
    assert [int(e["seed"]) for e in got["episodes"]] == [0, 2] and got["rejected"] == [7]
    np.testing.assert_array_equal(got["episodes"][1]["states"]["qpos"], np.full((4, 3), 2.0))
    assert int(got["episodes"][1]["success_step"]) == 12
    # regenerating one task keeps the others
    store.write_store(path, {"a": entry("fa2", seeds=(3,))})
    assert [int(e["seed"]) for e in store.read_store(path, "a", "fa2")["episodes"]] == [3]
    assert store.read_store(path, "b", "fb")["fingerprint"] == "fb"
    assert store.compare(path, "a", entry("fa2", seeds=(3,))) == "unchanged"
    assert store.compare(path, "a", entry("fa2", seeds=(4,))).startswith("CHANGED")


def test_missing_and_stale_files_name_the_fix(tmp_path):
    path = tmp_path / "paper_episodes.npz"
    with pytest.raises(store.MissingEpisodesError, match="--regenerate"):
        store.read_store(path, "a", "fa")
    store.write_store(path, {"a": entry("fa")})
    with pytest.raises(store.StaleEpisodesError, match=r"'a'.*another task model.*--regenerate"):
        store.read_store(path, "a", "changed")
    with pytest.raises(store.MissingEpisodesError, match=r"no paper episodes of task 'b'"):
        store.read_store(path, "b", "fb")
    flat = store.read_npz(path)
    store.write_npz(path, {**flat, "format": np.asarray("rzjax-completion-paper-episodes/0")})
    with pytest.raises(store.StaleEpisodesError, match="format"):
        store.read_store(path, "a", "fa")


def test_shipped_file_exists_and_holds_the_paper_tasks():
    flat = store.read_npz(store.default_store_path())
    assert str(flat["format"]) == store.FORMAT
    n = {t: int(flat[f"{t}/n_episodes"]) for t in ("open_drawer", "anymal_reach", "push_cube")}
    assert n == {"open_drawer": 2, "anymal_reach": 1, "push_cube": 1}
    assert int(flat["peg_insertion/n_episodes"]) == 1 and int(flat["stack_cube/n_episodes"]) == 1
    assert store.default_store_path().stat().st_size < 2_000_000  # states, not frames


def test_custom_handles_and_seeds_need_live_rollouts():
    h = TaskHandle("line", None, None, None, "goal", "cam", 4, "repr")
    with pytest.raises(store.MissingEpisodesError, match="rollout"):
        paper_fingerprint(h)
    with pytest.raises(ValueError, match="first_seed=3: needs paper_episodes='rollout'"):
        BenchConfig(first_seed=3)
    with pytest.raises(ValueError, match="paper_episodes"):
        BenchConfig(paper_episodes="frames")
    BenchConfig(first_seed=3, paper_episodes="rollout")  # fine


def test_model_digest_sees_a_changed_model():
    import mujoco

    xml = "<mujoco><worldbody><geom type='box' size='{s} 1 1'/></worldbody></mujoco>"
    a = mujoco.MjModel.from_xml_string(xml.format(s=1))
    assert store.model_digest(a) == store.model_digest(
        mujoco.MjModel.from_xml_string(xml.format(s=1))
    )
    assert store.model_digest(a) != store.model_digest(
        mujoco.MjModel.from_xml_string(xml.format(s=2))
    )
