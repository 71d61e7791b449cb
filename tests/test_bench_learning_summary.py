"""bench/learning.py's summary: seed groups, steps-to-threshold and the Reward-Zero comparison."""

import importlib.util
import json
import os
import sys

import numpy as np
import pytest

BENCH = os.path.join(os.path.dirname(__file__), "..", "bench", "learning.py")


@pytest.fixture(scope="module")
def learning():
    sys.path.insert(0, os.path.dirname(BENCH))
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


def _line(text: str, label: str) -> list[str]:
    line = next(ln for ln in text.splitlines() if ln.startswith(f"| {label} |"))
    return [c.strip() for c in line.strip(" |").split("|")]


def test_comparison_censors_unreached_seeds_and_judges_the_spread(learning, tmp_path):
    dense = [0.0, 0.2, 0.6, 0.85, 0.9]      # 50 % at 200k steps, 80 % at 300k
    faster = [0.0, 0.6, 0.9, 0.95, 0.95]    # 50 % at 100k steps, 80 % at 200k
    never = [0.0, 0.1, 0.3, 0.4, 0.45]      # never 50 %: censored at its last step, 400k
    out = str(tmp_path)
    _write(out, [_run("dense", 0, dense, 2.0), _run("dense", 1, never, 2.0),
                 _run("dense+zero", 0, faster, 3.0), _run("dense+zero", 1, faster, 3.0)])
    rows = learning.summarize(out)
    by = {r["reward"]: r for r in rows}
    assert by["dense"]["reached_50"] == "1/2" and by["dense+zero"]["reached_50"] == "2/2"
    text = (tmp_path / "reward_zero.md").read_text()
    cells = _line(text, "env steps to 50 % success_once")
    assert cells[1] == "≥ 0.30M ± 0.10M (1/2)" and cells[2] == "0.10M ± 0.00M (2/2)"
    assert cells[3] == "0.33 (censored)" and cells[4] == "yes"
    assert cells[5] == "0.20M, –(≥0.40M)" and cells[6] == "0.10M, 0.10M"
    cells = _line(text, "final success_once")
    assert cells[1] == "0.675 ± 0.225" and cells[2] == "0.950 ± 0.000" and cells[4] == "yes"
    # dense: 80 % after 3 evals x 2 s = 6 s, the other seed censored at 8 s; RZ: 2 x 3 s = 6 s
    cells = _line(text, "training s to 80 %")
    assert cells[1].startswith("≥ 7 s") and cells[3] == "0.86 (censored)"
    assert "oracle potential is the task's ground-truth progress" in text
    assert (tmp_path / "reward_zero_push_cube.png").stat().st_size > 1000


def test_spread_verdict_is_no_when_the_seeds_overlap(learning, tmp_path):
    a = [0.0, 0.6, 0.9]   # 50 % at 100k
    b = [0.0, 0.1, 0.7]   # 50 % at 200k
    _write(str(tmp_path), [_run("dense", 0, a, 1.0), _run("dense", 1, b, 1.0),
                           _run("dense+zero", 0, b, 1.0), _run("dense+zero", 1, a, 1.0)])
    learning.summarize(str(tmp_path))
    cells = _line((tmp_path / "reward_zero.md").read_text(), "env steps to 50 % success_once")
    assert cells[3] == "1.00" and cells[4] == "no"


def test_comparison_marks_shared_timings_and_needs_both_rewards(learning, tmp_path):
    out = str(tmp_path / "a")
    _write(out, [_run("dense", 0, [0.0, 0.9], 1.0, "shared"),
                 _run("dense+zero", 0, [0.0, 0.9], 1.0, "shared")])
    learning.summarize(out)
    assert "training s, shared card to 50 %" in (tmp_path / "a" / "reward_zero.md").read_text()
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
    """From the record's typed random_weights (RunInfo's), not from a search of the label."""
    run = _run("dense+zero", 0, [0.0, 0.9], 1.0)
    run["reward_model"] = "ViT-B-32 architecture, RANDOM WEIGHTS (test fixture, not CLIP)"
    run["random_weights"] = True
    _write(str(tmp_path / "a"), [run])
    rows = learning.summarize(str(tmp_path / "a"))
    assert rows[0]["random_weights"] is True
    assert "success means nothing" in (tmp_path / "a" / "table.md").read_text()
    run["random_weights"] = False  # the label alone marks nothing
    _write(str(tmp_path / "b"), [run])
    assert learning.summarize(str(tmp_path / "b"))[0]["random_weights"] is False
    assert "success means nothing" not in (tmp_path / "b" / "table.md").read_text()
