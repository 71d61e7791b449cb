"""bench/oracle_success.py's per-seed summary and the --impl flag (pure numpy; the MJX rollout needs
minutes)."""

import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "bench"))
from benchutil import parse_impls  # noqa: E402
from oracle_success import summarise  # noqa: E402


def test_summary_counts_first_latest_held_and_nan():
    succ = np.array([[0, 0, 1, 1],    # first at index 2, held
                     [0, 1, 1, 0],    # first at 1, lost by the end
                     [0, 0, 0, 0]])   # never
    nan = np.zeros_like(succ)
    nan[2, 3] = 1
    rnd = np.array([[0, 0, 0, 0], [0, 0, 0, 1], [0, 0, 0, 0]])
    r = summarise(succ, nan, rnd, [10, 11, 12])
    assert r["oracle_success"] == pytest.approx(2 / 3)
    assert r["random_success"] == pytest.approx(1 / 3)
    assert r["mean_first_success_step"] == pytest.approx(1.5)
    assert r["max_first_success_step"] == 2
    assert r["success_at_end"] == pytest.approx(1 / 3)
    assert r["nan_episodes"] == 1
    assert r["failed_seeds"] == [12]


def test_summary_without_any_success_and_bad_shapes():
    z = np.zeros((2, 5))
    r = summarise(z, z, z, [0, 1])
    assert r["oracle_success"] == 0.0 and np.isnan(r["mean_first_success_step"])
    assert r["max_first_success_step"] == -1 and r["failed_seeds"] == [0, 1]
    with pytest.raises(ValueError, match="seeds"):
        summarise(z, z, z, [0, 1, 2])


def test_impl_flag_lists_distinct_known_backends():
    assert parse_impls("jax") == ["jax"]
    assert parse_impls(" jax, warp ") == ["jax", "warp"]
    for bad in ("mjx", "jax,jax", "", ",", "jax,Warp"):
        with pytest.raises(ValueError, match=r"^--impl .*: expected distinct names from jax, warp"):
            parse_impls(bad)


@pytest.mark.parametrize("script", ["oracle_success", "env_throughput"])
def test_both_benchmarks_parse_impl_through_the_shared_flag(script, monkeypatch, capsys):
    """One --impl flag (benchutil.add_impl_flag) in every benchmark that takes it: parsed into
    a list at the door, a bad list one usage line (exit 2)."""
    import importlib

    module = importlib.import_module(script)
    monkeypatch.setattr(sys, "argv", [script, "--impl", " jax, warp "])
    assert module._parse().impl == ["jax", "warp"]
    monkeypatch.setattr(sys, "argv", [script])
    assert module._parse().impl == ["jax"]
    monkeypatch.setattr(sys, "argv", [script, "--impl", "jax,jax"])
    with pytest.raises(SystemExit) as e:
        module._parse()
    err = capsys.readouterr().err.strip().splitlines()
    assert e.value.code == 2
    assert err[-1].endswith("argument --impl: 'jax,jax': expected distinct names from jax, warp, "
                            "comma-separated"), err
