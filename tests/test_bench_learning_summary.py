"""bench/learning.py's summary: seed groups, steps-to-threshold and the Reward-Zero comparison."""

import importlib.util
import json
import os

import numpy as np
import pytest

BENCH = os.path.join(os.path.dirname(__file__), "..", "bench", "learning.py")


@pytest.fixture(scope="module")
def learning():
    spec = importlib.util.spec_from_file_location("bench_learning", BENCH)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def _run(reward: str, seed: int, curve: list[float], sec_per_eval: float, timing="exclusive"):
    steps = np.arange(len(curve)) * 100_000
    rows = [{"step": int(s), "train_s": float(i * sec_per_eval), "eval/success_once": c,
             "eval/success_at_end": c, "eval/return": 10 * c, "training/sps": 5e4}
            for i, (s, c) in enumerate(zip(steps, curve, strict=True))]
    return {"task": "push_cube", "variant": "default", "reward": reward, "seed": seed,
            "reward_model": "oracle", "rows": rows, "complete": True, "card": "TestCard",
            "timing": timing, "compile_s": 1.0,
            "final": {"success_once": curve[-1], "success_at_end": curve[-1],
                      "return": 10 * curve[-1]}}


def _write(out, runs):
    os.makedirs(os.path.join(out, "runs"), exist_ok=True)
    for r in runs:
        name = f"{r['task']}__{r['variant']}__{r['reward']}__seed{r['seed']}.json"
        with open(os.path.join(out, "runs", name.replace("+", "_")), "w") as f:
            json.dump(r, f)


def test_comparison_ratio_and_reached_counts(learning, tmp_path):
    dense = [0.0, 0.2, 0.6, 0.85, 0.9]      # 50 % at 200k steps, 80 % at 300k
    faster = [0.0, 0.6, 0.9, 0.95, 0.95]    # 50 % at 100k steps, 80 % at 200k
    never = [0.0, 0.1, 0.3, 0.4, 0.45]      # never 50 %
    out = str(tmp_path)
    _write(out, [_run("dense", 0, dense, 2.0), _run("dense", 1, never, 2.0),
                 _run("dense+zero", 0, faster, 3.0), _run("dense+zero", 1, faster, 3.0)])
    rows = learning.summarize(out)
    by = {r["reward"]: r for r in rows}
    assert by["dense"]["reached_50"] == "1/2" and by["dense+zero"]["reached_50"] == "2/2"
    assert by["dense"]["steps_to_50"] == pytest.approx(200_000)
    assert by["dense+zero"]["steps_to_80"] == pytest.approx(200_000)
    text = (tmp_path / "reward_zero.md").read_text()
    line50 = next(ln for ln in text.splitlines() if "env steps to 50 %" in ln)
    # RZ reaches 50 % in half the steps of dense (100k vs 200k)
    assert line50.rstrip(" |").endswith("0.50"), line50
    assert "(1/2)" in line50 and "(2/2)" in line50
    line_s = next(ln for ln in text.splitlines() if "train s to 80 %" in ln)
    # dense: 3 evals x 2 s = 6 s; RZ: 2 evals x 3 s = 6 s -> ratio 1.00
    assert line_s.rstrip(" |").endswith("1.00"), line_s
    assert "shared card" not in text


def test_comparison_marks_shared_timings_and_needs_both_rewards(learning, tmp_path):
    out = str(tmp_path / "a")
    _write(out, [_run("dense", 0, [0.0, 0.9], 1.0, "shared"),
                 _run("dense+zero", 0, [0.0, 0.9], 1.0, "shared")])
    learning.summarize(out)
    assert "shared card: seconds not comparable" in (tmp_path / "a" / "reward_zero.md").read_text()
    only_dense = str(tmp_path / "b")
    _write(only_dense, [_run("dense", 0, [0.0, 0.9], 1.0)])
    learning.summarize(only_dense)
    assert not os.path.exists(os.path.join(only_dense, "reward_zero.md"))


def test_variant_overrides_reach_task_ppo_and_reward(learning):
    name, task, ppo, reward = learning.parse_variant(
        "b05:task.terminate_on_success=true,ppo.num_envs=64,reward.beta=0.5,reward.interval=25")
    assert name == "b05"
    assert task == {"terminate_on_success": True}
    assert ppo == {"num_envs": 64}
    assert reward == {"beta": 0.5, "interval": 25}
    with pytest.raises(ValueError, match="reward.FIELD=VALUE"):
        learning.parse_variant("x:critic.lr=1")
    with pytest.raises(ValueError, match="needs a name"):
        learning.parse_variant(":ppo.num_envs=8")


def test_random_weight_clip_rows_are_labelled(learning, tmp_path):
    run = _run("dense+zero", 0, [0.0, 0.9], 1.0)
    run["reward_model"] = "ViT-B-32 architecture, RANDOM WEIGHTS (test fixture, not CLIP)"
    _write(str(tmp_path), [run])
    learning.summarize(str(tmp_path))
    assert "success means nothing" in (tmp_path / "table.md").read_text()
