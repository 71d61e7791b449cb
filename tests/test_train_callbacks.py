"""The hand-offs of train(): the Brax callback order it relies on, RunInfo, rows before params.

Tiny CPU runs of the point_mass toy (Euler physics): a few seconds of compile each.
"""

import pytest
from brax.training.agents.ppo import train as ppo_train

from rzjax import brax_compat, tasks
from rzjax.experiment import Callback, RunInfo, experiment
from rzjax.train import train

TINY = dict(
    num_envs=8,
    num_minibatches=4,
    unroll_length=5,
    num_updates_per_batch=2,
    num_evals=3,
    num_eval_envs=4,
    policy_hidden=(16, 16),
    value_hidden=(16, 16),
)


def test_brax_calls_policy_params_fn_before_progress_fn_at_every_epoch():
    """What train()'s _EvalSchedule relies on (Brax 0.14.2, run_evals=False): for step 0 and
    after every epoch, policy_params_fn(step) comes first and progress_fn(step) with the epoch's
    training metrics (no episode/ keys) follows with the same step; the training-episode
    metrics arrive through progress_fn while the epoch runs, before its policy_params_fn."""
    brax_compat.install()
    ppo = tasks.ppo_config("point_mass", num_timesteps=600, **TINY)
    events = []

    def progress_fn(step, metrics):
        kind = "episodes" if any(k.startswith("episode/") for k in metrics) else "epoch"
        events.append((kind, int(step)))

    def policy_params_fn(step, make_policy, params):
        events.append(("params", int(step)))

    ppo_train.train(
        tasks.make("point_mass"),
        **ppo.brax_kwargs(),
        episode_length=50,
        network_factory=ppo.network_factory(),
        seed=0,
        run_evals=False,
        num_eval_envs=ppo.num_eval_envs,
        log_training_metrics=True,
        training_metrics_steps=ppo.env_steps_per_update,
        progress_fn=progress_fn,
        policy_params_fn=policy_params_fn,
    )
    boundaries = [e for e in events if e[0] != "episodes"]
    steps = [s for kind, s in boundaries if kind == "params"]
    assert steps[0] == 0 and len(steps) == ppo.num_evals and steps == sorted(steps)
    assert steps[-1] == ppo.trained_steps() == 640  # 600 asked: Brax trains whole epochs
    expected = [("params", 0)] + [e for s in steps[1:] for e in (("params", s), ("epoch", s))]
    assert boundaries == expected
    episodes = [i for i, e in enumerate(events) if e[0] == "episodes"]
    assert episodes, "log_training_metrics=True sends episode metrics through progress_fn"
    first_epoch_end = events.index(("params", steps[1]))
    assert events.index(("params", 0)) < episodes[0] < first_epoch_end


class Recorder(Callback):
    def __init__(self):
        self.calls = []

    def on_start(self, run):
        self.calls.append(("start", run))

    def on_eval(self, row):
        self.calls.append(("eval", int(row["step"])))

    def on_params(self, step, params):
        self.calls.append(("params", step))

    def on_end(self, result):
        self.calls.append(("end", result))


@pytest.mark.parametrize("evaluate", [True, False])
def test_run_info_then_every_row_before_its_parameters(evaluate):
    config = experiment(
        "point_mass",
        "dense",
        seed=1,
        num_timesteps=600,
        evaluate=evaluate,
        final_eval_envs=4,
        **TINY,
    )
    rec = Recorder()
    result = train(config, [rec])
    kind, run = rec.calls[0]
    assert kind == "start" and isinstance(run, RunInfo)
    assert run.config is config and run.start_step == 0 and run.restore is None
    assert run.reward_model == "none (dense reward)" and run.episode_length == 50
    assert run.tag == "point_mass dense seed=1 reward_model=none (dense reward)"
    assert run.random_weights is False
    assert rec.calls[-1] == ("end", result)
    body = rec.calls[1:-1]
    evals = [s for k, s in body if k == "eval"]
    params = [s for k, s in body if k == "params"]
    assert evals == [int(r["step"]) for r in result.metrics]
    assert evals[0] == (0 if evaluate else params[0])  # the initial row needs an evaluation
    assert params and len(params) == config.ppo.num_evals - 1
    for step in params:  # a checkpoint only after the row of its step
        assert body.index(("eval", step)) < body.index(("params", step))
    assert ("eval/success_once" in result.metrics[-1]) is evaluate


class _StartedError(Exception):
    pass


@pytest.mark.parametrize("clip_name, random", [("tiny-random", True), (None, False)])
def test_run_info_says_whether_the_reward_scores_with_random_weights(clip_name, random):
    """A typed fact in RunInfo (rzjax.clip.has_random_weights), not a search of the label."""
    from rzjax import clip
    from rzjax.reward.config import RewardZeroConfig

    potential = "clip_direct" if clip_name else "oracle"
    config = experiment("point_mass", "dense+zero", seed=0, num_timesteps=600,
                        reward_config=RewardZeroConfig(potential=potential, resolution=32),
                        **TINY)
    seen = []

    class StopAtStart(Callback):
        def on_start(self, run):
            seen.append(run)
            raise _StartedError  # before Brax compiles anything

    model = clip.load(clip_name) if clip_name else None
    with pytest.raises(_StartedError):
        train(config, [StopAtStart()], clip_model=model)
    assert seen[0].random_weights is random
    assert clip.has_random_weights(model) is random and not clip.has_random_weights(object())


def test_epoch_row_keeps_the_newest_episode_metrics_when_no_episode_ended():
    """Brax logs a window's episode metrics only if an episode ended in it (the other windows
    carry only episode/sps): the epoch row keeps each key's newest value."""
    from types import SimpleNamespace

    from rzjax.train import _EvalSchedule

    run = SimpleNamespace(config=SimpleNamespace(seed=0), env=None, episode_length=50,
                          start_step=0, restore=None)
    schedule = _EvalSchedule(run, callbacks=[])
    schedule.progress_fn(100, {"episode/sps": 5.0, "episode/potential/mean": 0.25,
                               "episode/sum_reward": 3.0})
    schedule.progress_fn(200, {"episode/sps": 7.0})  # no episode ended in this window
    schedule.progress_fn(200, {"training/policy_loss": 0.5, "training/sps": 9.0})
    row = schedule.rows[-1]
    assert row["episode/potential/mean"] == 0.25 and row["episode/sum_reward"] == 3.0
    assert row["episode/sps"] == 7.0 and row["training/policy_loss"] == 0.5


def test_restore_is_a_resume_point_that_reaches_run_info():
    """train(restore=...) takes the ResumePoint run_folder.prepare returns; its checkpoint and
    step reach RunInfo (a bare (path, step) tuple is refused in one line, before any work)."""
    from rzjax.train import ResumePoint

    config = experiment("point_mass", "dense", num_timesteps=600, **TINY)
    with pytest.raises(TypeError, match=r"restore=\('ckpt', 100\): expected a ResumePoint"):
        train(config, restore=("ckpt", 100))
    seen = []

    class StopAtStart(Callback):
        def on_start(self, run):
            seen.append(run)
            raise _StartedError  # before Brax loads the (made-up) checkpoint

    with pytest.raises(_StartedError):
        train(config, [StopAtStart()], restore=ResumePoint("ckpt/000000000200", 200))
    run = seen[0]
    assert (run.restore, run.start_step) == ("ckpt/000000000200", 200)
    assert run.end_step == config.ppo.trained_steps(200)
