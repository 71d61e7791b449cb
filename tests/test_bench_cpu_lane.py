"""bench/cpu_learning.py, the learning benchmark's CPU lane: plan expansion, skip and redo."""

import importlib.util
import json
import os
import sys

import pytest

BENCH = os.path.join(os.path.dirname(__file__), "..", "bench")
# a point_mass run small enough to train in seconds on a CPU (two evaluations)
SMALL = ("--steps 2000 --eval-envs 8 --final-eval-envs 8 --variant "
         "small:ppo.num_envs=8,ppo.num_minibatches=4,ppo.unroll_length=5,ppo.num_evals=2")


@pytest.fixture(scope="module")
def lane():
    sys.path.insert(0, BENCH)
    spec = importlib.util.spec_from_file_location("bench_cpu_learning",
                                                  os.path.join(BENCH, "cpu_learning.py"))
    mod = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = mod  # its dataclasses look their module up
    spec.loader.exec_module(mod)
    return mod


def _plan(tmp_path, text: str) -> str:
    path = tmp_path / "plan.txt"
    path.write_text(text)
    return str(path)


def test_plan_lines_expand_to_single_runs_once_each(lane, tmp_path):
    plan = _plan(tmp_path, "# comment\n"
                 "pair --tasks push_cube --seeds 0 1 --rewards dense dense+zero --steps 100\n\n"
                 "again --tasks push_cube --seeds 1 --rewards dense --steps 100  # a duplicate\n"
                 "abl --tasks push_cube --seeds 0 --rewards dense+zero "
                 "--variant b05:reward.beta=0.5\n")
    runs = lane.expand(lane.parse_plan(plan))
    names = [r.name for r in runs]
    assert names == ["push_cube__default__dense__seed0", "push_cube__default__dense_zero__seed0",
                     "push_cube__default__dense__seed1", "push_cube__default__dense_zero__seed1",
                     "push_cube__b05__dense_zero__seed0"]
    assert runs[2].plan_line == "pair"  # the first line naming a run owns it
    b05 = runs[-1].argv
    assert b05[b05.index("--variant") + 1] == "b05:reward.beta=0.5"
    assert b05[b05.index("--seeds") + 1] == "0" and b05.count("--seeds") == 1
    assert runs[0].steps == 100 and runs[-1].steps is None


def test_plan_errors_name_the_line(lane, tmp_path):
    with pytest.raises(ValueError, match="'x'.*sets --out"):
        lane.expand(lane.parse_plan(_plan(tmp_path, "x --tasks push_cube --out elsewhere\n")))
    with pytest.raises(ValueError, match="'y'.*bad learning.py arguments"):
        lane.expand(lane.parse_plan(_plan(tmp_path, "y --no-such-flag\n")))
    with pytest.raises(ValueError, match="no arguments"):
        lane.parse_plan(_plan(tmp_path, "lonely\n"))


def test_tau_plan_builds_its_reward_configs(lane):
    from rzjax.overrides import parse_variant
    from rzjax.reward.config import RewardZeroConfig

    runs = lane.expand(lane.parse_plan(os.path.join(BENCH, "plans", "cpu_push_cube_tau.txt")))
    assert sorted(r.name for r in runs) == sorted(
        f"push_cube__{v}__dense_zero__seed{s}" for v in ("tauabs", "taurel") for s in (0, 1, 2))
    configs = {}
    for r in runs:
        argv = list(r.argv)
        assert "--train-metrics" in argv and r.steps == 1600000
        name, task_over, ppo_over, reward_over = parse_variant(argv[argv.index("--variant") + 1])
        assert task_over == {} and ppo_over == {}
        configs[name] = RewardZeroConfig(potential="oracle", **reward_over)
    for cfg in configs.values():  # the oracle rescaled into CLIP-direct's range
        assert (cfg.oracle_start, cfg.oracle_goal) == (-0.15, 0.05)
    assert configs["tauabs"].tau_mode == "absolute"
    assert configs["taurel"].tau_mode == "relative"


def test_run_state_and_estimate(lane, tmp_path):
    runs = tmp_path / "runs"
    runs.mkdir()
    (runs / "a.json").write_text(json.dumps({"complete": True}))
    (runs / "b.json").write_text(json.dumps({"complete": False}))
    (runs / "c.json").write_text("{truncated")
    states = [lane.run_state(str(tmp_path), n) for n in "abcd"]
    assert states == ["done", "cut", "cut", "todo"]
    run = lane.Run("r", "l", (), 1000)
    # four 1000-step runs at 10 steps/s + 5 s each, on two jobs: two per job
    assert lane.estimate_s([run] * 4, 2, 10.0, 5.0, 0) == pytest.approx(210.0)
    assert lane.estimate_s([], 2, 10.0, 5.0, 0) == 0.0


def _mtimes(out):
    folder = os.path.join(out, "runs")
    return {p: os.stat(os.path.join(folder, p)).st_mtime_ns for p in os.listdir(folder)}


@pytest.mark.slow
def test_lane_skips_finished_runs_and_redoes_a_cut_off_one(lane, tmp_path, capsys):
    out = str(tmp_path / "out")
    plan = _plan(tmp_path, f"toy --tasks point_mass --rewards dense --seeds 0 1 {SMALL}\n")
    assert lane.main([plan, "--out", out, "--jobs", "2"]) == 0
    names = ["point_mass__small__dense__seed0.json", "point_mass__small__dense__seed1.json"]
    for n in names:
        with open(os.path.join(out, "runs", n)) as f:
            rec = json.load(f)
        assert rec["complete"] and rec["card"] == "cpu" and rec["timing"] == "cpu"
        assert rec["ppo"]["num_envs"] == 8 and len(rec["rows"]) >= 2
    assert os.path.exists(os.path.join(out, "results.csv"))
    first = _mtimes(out)

    capsys.readouterr()
    assert lane.main([plan, "--out", out, "--jobs", "2"]) == 0  # everything complete
    said = capsys.readouterr().out
    assert said.count("skip (complete)") == 2 and "[lane] start" not in said
    assert _mtimes(out) == first

    # a run cut off mid-way: its JSON was written after an evaluation but never completed
    cut = os.path.join(out, "runs", names[1])
    with open(cut) as f:
        rec = json.load(f)
    rec["complete"], rec["final"] = False, None
    with open(cut, "w") as f:
        json.dump(rec, f)
    assert lane.main([plan, "--out", out, "--jobs", "2"]) == 0
    said = capsys.readouterr().out
    assert "redo (cut off)" in said and said.count("[lane] start") == 1
    after = _mtimes(out)
    assert after[names[0]] == first[names[0]] and after[names[1]] != first[names[1]]
    with open(cut) as f:
        assert json.load(f)["complete"]


def test_plan_lines_added_while_the_lane_runs_are_picked_up(lane, tmp_path, monkeypatch):
    out = str(tmp_path)
    os.makedirs(os.path.join(out, "runs"))

    def fake_launch(run, out_dir, python):  # a "run" that completes at once
        path = os.path.join(out_dir, "runs", run.name + ".json")
        code = f"import json; json.dump({{'complete': True}}, open({path!r}, 'w'))"
        return lane.subprocess.Popen([sys.executable, "-c", code])

    monkeypatch.setattr(lane, "launch", fake_launch)
    first, added = lane.Run("a", "l", (), 1), lane.Run("b", "l", (), 1)
    # the lane started with one run; by the time it finished, the plan had a second line
    codes = lane.schedule([first], out, 1, sys.executable, refresh=lambda: [first, added])
    assert codes == {"a": 0, "b": 0}
    assert lane.run_state(out, "b") == "done"
