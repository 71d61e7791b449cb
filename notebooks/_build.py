"""Generate the rzjax notebooks (outputs stripped) from the cell sources below.

    python notebooks/_build.py            # rewrite notebooks/*.ipynb
    python notebooks/_build.py --check    # exit 1 if a stored notebook differs from its source

The notebooks are data; this script is their source of truth, so edit the cells here, rerun it,
and commit both. tests/test_notebooks.py executes every notebook at CI size.
"""

from __future__ import annotations

import sys
from pathlib import Path

import nbformat

HERE = Path(__file__).resolve().parent

SIZE_SWITCH = '''\
import os

# Size switch: RZJAX_NOTEBOOK_SMALL=1 (set by tests/test_notebooks.py) or a CI environment makes
# everything tiny so the notebook runs on a CPU in a minute or two. Set SMALL = False by hand
# for the full-size run (real CLIP, 224 px frames; a GPU is recommended).
SMALL = (os.environ.get("RZJAX_NOTEBOOK_SMALL", "0") == "1"
         or os.environ.get("CI", "").lower() in ("1", "true"))
print("SMALL =", SMALL)'''

# Shown whenever the reward model is the random-weight fixture (the cells fill in the label).
RANDOM_WARNING = (
    '"**⚠ The reward model is %s.** These are RANDOM WEIGHTS, a test fixture, "\n'
    '                     "not CLIP: every potential below is noise and only shows that the "\n'
    '                     "pipeline runs. Set SMALL = False with real weights cached for "\n'
    '                     "meaningful numbers."'
)

LOAD_CLIP = '''\
import rzjax.clip as rzclip

if SMALL:
    clip_model = rzclip.tiny_random(seed=0)
else:
    try:  # cached conversion, else download + convert (see docs/clip.md for offline machines)
        clip_model = rzclip.load("ViT-B-32")
    except rzclip.WeightsUnavailableError as err:
        print(err)
        clip_model = rzclip.tiny_random(seed=0)
clip_label = rzclip.describe(clip_model.config)
if clip_model.config.random_fixture:
    display(Markdown({WARNING} % clip_label))
else:
    print("reward model:", clip_label)'''.replace("{WARNING}", RANDOM_WARNING)


# ---------------------------------------------------------------------------------------------
NB01 = [
    ("md", """\
# rzjax quickstart: a task, a frame, CLIP and the Reward-Zero potential

This notebook walks through the pieces of rzjax on one task, **PushCube** (push the blue cube
into the red/white target):

1. make the task (a Brax env running MJX physics),
2. render a frame with rzjax's in-graph renderer,
3. load CLIP (real ViT-B/32 weights when available, otherwise a tiny random-weight test fixture),
4. embed the goal sentence,
5. roll out the task's scripted oracle with `lax.scan`,
6. plot the Reward-Zero potential Φ(s) along the episode, next to the frames.

Everything below is plain JAX: each step is a pure function that can be `jit`-compiled and
`vmap`-ed."""),
    ("code", SIZE_SWITCH),
    ("code", """\
from pathlib import Path

import jax
import jax.numpy as jnp
import matplotlib.pyplot as plt
import numpy as np
from IPython.display import Markdown, display

from rzjax import tasks
from rzjax.reward import RewardZeroConfig, potentials, shaping
from rzjax.tasks.base import oracle

H = W = 48 if SMALL else 224  # render size (CLIP resizes to its own input size)
OUT = Path(os.environ.get("RZJAX_NOTEBOOK_OUT", "notebook_outputs")) / "01_quickstart"
OUT.mkdir(parents=True, exist_ok=True)
print(f"JAX {jax.__version__} on {jax.devices()[0].platform}; frames {H}x{W}")"""),
    ("md", """\
## 1. Make a task

`rzjax.tasks.make(name)` builds a task from the registry; keyword arguments override fields of
its frozen config (`tasks.make("push_cube", episode_length=100)`). A task is a
`brax.envs.base.Env`: `reset(rng)` and `step(state, action)` are pure, the state's
`pipeline_state` is the `mjx.Data`."""),
    ("code", """\
env = tasks.make("push_cube")
print("tasks available:", tasks.names())
print(f"name={env.name!r} goal={env.goal!r} camera={env.camera!r}")
print(f"episode_length={env.episode_length} control dt={env.dt}s "
      f"observation_size={env.observation_size} action_size={env.action_size}")"""),
    ("md", """\
## 2. Render a frame

`env.render_fn(height, width)` returns a pure `mjx.Data -> uint8[H, W, 3]` function of the
task's camera, so rendering can sit inside the same compiled graph as physics (and be
`vmap`-ed over thousands of envs on a GPU). The first call compiles; later calls are fast."""),
    ("code", """\
state0 = jax.jit(env.reset)(jax.random.PRNGKey(0))
render = env.render_fn(H, W)
frame0 = np.asarray(jax.jit(render)(state0.pipeline_state))

fig, ax = plt.subplots(figsize=(3, 3))
ax.imshow(frame0)
ax.set_title(f"{env.name} reset ({H}x{W})", fontsize=9)
ax.axis("off")
plt.show()"""),
    ("md", """\
## 3. Load CLIP

`rzjax.clip.load("ViT-B-32")` returns `(params, config, tokenizer)`: converted OpenAI weights
from the local cache, downloaded and converted on first use. Without weights (or under CI) the
notebook falls back to `rzjax.clip.tiny_random()`, a tiny model with **random weights**: a test
fixture that exercises exactly the same code path but knows nothing about images or language."""),
    ("code", LOAD_CLIP),
    ("md", """\
## 4. Embed the goal

The goal sentence is tokenised on the host (CLIP's BPE, 77 tokens) and encoded once by the
text tower; the result is an L2-normalised vector."""),
    ("code", """\
params, config, tokenizer = clip_model
tokens = jnp.asarray(tokenizer([env.goal]))  # int32[1, 77]
goal_emb = rzclip.encode_text(params, tokens, config)[0]
norm = float(jnp.linalg.norm(goal_emb))
print(f"goal {env.goal!r} -> embedding {goal_emb.shape}, norm {norm:.3f}")"""),
    ("md", """\
## 5. Roll out the oracle

Every task has a scripted solver, `oracle(task)` (= `task.make_oracle()`), with pure
`init(state)` and `act(ostate, state)`. One episode is therefore a `lax.scan`, compiled once.
We keep every step's `mjx.Data` and the task's ground-truth `progress(state)` in [0, 1]."""),
    ("code", """\
solver = oracle(env)


@jax.jit
def rollout(state):
    def body(carry, _):
        s, o = carry
        action, o = solver.act(o, s)
        s = env.step(s, action)
        return (s, o), (s.pipeline_state, env.progress(s), s.metrics["success"])

    _, traj = jax.lax.scan(body, (state, solver.init(state)), None, length=env.episode_length)
    # Prepend the reset state so index t is the state after t control steps.
    datas, progress, success = traj
    datas = jax.tree_util.tree_map(
        lambda a, b: jnp.concatenate([a[None], b]), state.pipeline_state, datas)
    return datas, jnp.concatenate([env.progress(state)[None], progress]), success


datas, progress, success = rollout(state0)
progress = np.asarray(progress)
success = np.asarray(success)
first = int(np.argmax(success)) + 1 if success.any() else None
when = f"at step {first}" if first else "never"
print(f"oracle episode: {len(progress) - 1} steps, success {when}, "
      f"final progress {progress[-1]:.2f}")"""),
    ("md", """\
## 6. The Reward-Zero potential along the episode

Render every state (one `vmap`-ed render call), embed the frames with the image tower and
evaluate the paper's CLIP-direct potential

Φ(s) = α · cos(f_I(s), f_T(goal)) − (1 − α) · cos(f_I(s), f_I(s₀)),  α = 0.7,

where s₀ is the first frame of the episode (the baseline penalty rewards moving away from the
start). Reward-Zero's per-step reward adds a progress-gated completion bonus to the potential
difference: R_t = (Φ_t − Φ_{t−1}) + β · σ(k(Φ_t − τ)) · (1 + max(0, Φ_t − Φ_{t−1})), with the
paper's β = 0.1, τ = 0.7, k = 10 (`RewardZeroConfig` defaults)."""),
    ("code", """\
frames = np.asarray(jax.jit(jax.vmap(render))(datas))  # uint8[T+1, H, W, 3]
embed = jax.jit(rzclip.embed_frames, static_argnums=2)
img_emb = embed(params, jnp.asarray(frames), config)  # float32[T+1, D], L2-normalised

cfg = RewardZeroConfig()
phi = np.asarray(potentials.clip_direct_potential(img_emb, goal_emb, img_emb[0], cfg.alpha))
goal_sim = np.asarray(potentials.cosine(img_emb, goal_emb))
r_zero, act = shaping.completion_reward(
    phi[1:], phi[:-1], r_base=cfg.r_base, beta=cfg.beta, tau=cfg.tau, k=cfg.k)
r_zero = np.asarray(r_zero)
np.savez(OUT / "episode.npz", progress=progress, phi=phi, goal_sim=goal_sim, r_zero=r_zero)
print(f"potential range [{phi.min():.3f}, {phi.max():.3f}]; "
      f"Reward-Zero return {r_zero.sum():.3f}")"""),
    ("code", """\
n_strip = 6
strip = np.linspace(0, len(frames) - 1, n_strip).round().astype(int)
steps = np.arange(len(frames))

fig = plt.figure(figsize=(12, 6.5))
grid = fig.add_gridspec(3, n_strip, height_ratios=[1.1, 1.4, 1.0])
for i, t in enumerate(strip):
    ax = fig.add_subplot(grid[0, i])
    ax.imshow(frames[t])
    ax.set_title(f"step {t}, progress {progress[t]:.2f}", fontsize=8)
    ax.axis("off")
ax = fig.add_subplot(grid[1, :])
ax.plot(steps, phi, "C0-", label="Φ CLIP-direct (α = 0.7)")
ax.plot(steps, cfg.alpha * goal_sim, "C0:", label="α · cos(image, goal)")
ax.set_ylabel("potential")
for t in strip:
    ax.axvline(t, color="0.85", lw=0.8, zorder=0)
ax2 = ax.twinx()
ax2.plot(steps, progress, "C2--", label="task progress (ground truth)")
ax2.set_ylabel("progress", color="C2")
ax2.set_ylim(-0.05, 1.05)
lines = ax.get_legend_handles_labels()[0] + ax2.get_legend_handles_labels()[0]
ax.legend(lines, [ln.get_label() for ln in lines], fontsize=8, loc="upper left")
ax.set_title(f"{env.name}: {env.goal!r} — reward model: {clip_label}", fontsize=9)
ax = fig.add_subplot(grid[2, :])
ax.bar(steps[1:], r_zero, color="C1", width=0.8)
ax.set_xlabel("control step")
ax.set_ylabel("Reward-Zero R_t")
fig.tight_layout()
fig.savefig(OUT / "potential_along_episode.png", dpi=100)
plt.show()"""),
    ("code", """\
from scipy.stats import spearmanr

rho = spearmanr(progress, phi).statistic
note = (" (random weights: this says nothing about CLIP; the baseline-penalty term alone "
        "changes with any visual change)" if config.random_fixture else "")
display(Markdown(f"Spearman ρ between ground-truth progress and Φ over the episode: "
                 f"**{rho:.2f}**{note}."))"""),
    ("md", """\
## Where next

* `02_completion_sense.ipynb`: the paper's completion-sense benchmark (does Φ rise with
  completion?) on every task.
* `03_training.ipynb`: PPO with the dense reward vs dense + Reward-Zero.
* `04_reward_in_your_brax_env.ipynb`: put Reward-Zero on your own Brax / MJX env."""),
]

# ---------------------------------------------------------------------------------------------
NB02 = [
    ("md", """\
# Completion sense: does the potential rise as the task gets done?

Reward-Zero's §4.1 checks a language potential **offline**, before any RL: take successful
episodes, pick keyframes at 0 %, 33 %, 66 % and 100 % completion, and ask whether Φ increases
from one keyframe to the next. `rzjax.completion` reproduces that mini benchmark on rzjax's own
MJX renders (scripted oracle rollouts, keyframes chosen in-graph from the task's ground-truth
`progress`), and adds a seeded variant (many episodes, more stages, bootstrap confidence
intervals) and a distractor control (the same frames scored against another task's goal).

The command-line version is `python bench/completion_sense.py` (see docs/completion_sense.md);
this notebook calls the same importable API."""),
    ("code", SIZE_SWITCH),
    ("code", """\
from pathlib import Path

import numpy as np
from IPython.display import Image, Markdown, display

from rzjax.completion.figures import write_figures
from rzjax.completion.metrics import EPSILON, episode_metrics
from rzjax.completion.benchmark import BenchConfig, run_benchmark
from rzjax.completion.report import write_tables
from rzjax.reward import ClipEmbedder

OUT = Path(os.environ.get("RZJAX_NOTEBOOK_OUT", "notebook_outputs")) / "02_completion_sense"
OUT.mkdir(parents=True, exist_ok=True)"""),
    ("md", """\
## The metrics

For one episode with keyframe potentials Φ₀, Φ₁, …, Φ_K (ordered by increasing completion), the
reward of a forward transition is the potential difference R_i = Φ_{i+1} − Φ_i, and ε = 0.001:

* **FTA (forward transition accuracy)**: the number (or fraction) of forward transitions with
  R_i > ε. The paper's set has 6 episodes × 3 transitions = 18. A potential that tracks progress
  gets 18/18.
* **J+ (positive jump)**: per episode, whether the single jump from the first (0 %) to the last
  (100 %) keyframe is rewarded, Φ_K − Φ₀ > ε. It asks "is the finished state better than the
  start?", ignoring what happens in between.
* **Mono (monotonicity)**: the episode's potentials rise strictly at every consecutive pair
  (the paper's table counts such episodes; we also report the fraction of rising pairs). Ties
  count as not rising.
* **Spearman ρ**: rank correlation between nominal completion and Φ over an episode's keyframes,
  averaged over episodes; 1 = perfectly ordered, 0 = no relation, −1 = reversed. It is
  undefined (reported separately, never silently 0) when Φ is constant.

The benchmark also times each potential (**latency**: one frame to one potential, compiled and
warm). The potentials compared are CLIP-direct with several α (α = 0.7 with the baseline penalty
is the paper's configuration) and VLM-RM's goal-baseline projection."""),
    ("md", """\
## The image/text model

Real CLIP ViT-B/32 when its converted weights are available; otherwise (and under CI) the tiny
random-weight fixture, which runs the same code but whose numbers mean nothing."""),
    ("code", LOAD_CLIP + "\n"
     "embedder = ClipEmbedder(clip_model)  # the adapter the reward wrapper uses too\n"
     "print('embedder:', embedder.name)"),
    ("md", """\
## Run the benchmark

`BenchConfig()` is the full benchmark: the paper's six episodes (OpenCabinetDrawer ×2,
AnymalC-Reach, PushCube, PegInsertionSide, StackCube), 20 seeded episodes per task at 11 stages,
and the distractor variant. Under `SMALL` it is one task, two seeds, five stages and 48 px
frames. Oracle rollouts dominate the cost on CPU (compiling the MJX step); they are cached under
`OUT/cache`, so rerunning with another model only embeds and scores."""),
    ("code", """\
if SMALL:
    bench = BenchConfig(tasks=("push_cube",), seeds=2, n_seeded_stages=5, run_distractor=False,
                        height=48, width=48, alphas=(1.0, 0.7), n_boot=100, latency_repeats=2,
                        rollout_batch=2)
else:
    bench = BenchConfig()
print(bench)
res = run_benchmark(bench, embedder, out_dir=OUT)
tables = write_tables(res, OUT)
figures = write_figures(res, OUT)
print({k: round(v, 1) for k, v in res.timings.items()})"""),
    ("md", """\
## The table

Paper rows are *quoted* (ManiSkill frames, A30 GPU); our rows are *measured* on rzjax frames
with the model named in the header. The full report (seeded variant with confidence intervals,
per-task rows, distractor control) is `OUT/report.md`; the same numbers are in `table.csv`,
`seeded.csv` and `episodes.csv`."""),
    ("code", """\
display(Markdown(tables["md"].read_text()))"""),
    ("md", """\
## Keyframes and potential curves

Each row of the grid is one paper episode, each column one completion stage (with the actual
progress of the chosen frame). The curves plot Φ against completion for every method; a
potential with good completion sense rises from left to right."""),
    ("code", """\
display(Image(filename=str(figures["keyframes"])))"""),
    ("code", """\
display(Image(filename=str(figures["potentials"])))
if "seeded" in figures:
    display(Image(filename=str(figures["seeded"])))"""),
    ("md", """\
## The metrics by hand

The metric functions are plain NumPy on one episode's potentials, so they are easy to check.
Here is the paper configuration (CLIP-direct, α = 0.7) on the first paper episode:"""),
    ("code", """\
ref = next(m.key for m in res.methods if m.highlight)
score = res.paper[ref][0]
m = episode_metrics(score.stages, score.potentials, eps=EPSILON)
rows = ["| stage | progress | Φ | R to next |", "|---|---|---|---|"]
for i, (s, p, f) in enumerate(zip(score.stages, score.progress, score.potentials, strict=True)):
    r = f"{score.potentials[i + 1] - f:+.4f}" if i + 1 < len(score.stages) else ""
    rows.append(f"| {s:.0%} | {p:.2f} | {f:.4f} | {r} |")
display(Markdown(f"**{score.task} seed {score.seed}, {ref}**\\n\\n" + "\\n".join(rows)))
print(f"FTA {m.fta_hits}/{m.n_transitions}  J+ {m.jump}  Mono {m.monotonic}  "
      f"rising pairs {m.rising_fraction:.2f}  Spearman rho {m.rho:.2f}")"""),
]

# ---------------------------------------------------------------------------------------------
NB03 = [
    ("md", """\
# Training: dense reward vs dense + Reward-Zero

`rzjax.train` runs Brax PPO with the task's dense reward, with Reward-Zero alone, or with both
(`r = r_env + w · R`). Physics, rendering, CLIP and the Reward-Zero shaping all run inside
Brax's compiled training epoch. The command-line equivalent of this notebook is

```bash
python -m rzjax.train --task push_cube --compare --seeds 0 1 2 --clip ViT-B-32
```

Here we call the same `train_one` function twice, plot the learning curves and training
dynamics, and make a video of the trained policy. Under `SMALL` the task is the 2-D point-mass
toy of `rzjax.reward.toy` (analytic physics, tiny networks, a few PPO updates) with the
random-weight CLIP fixture: it shows the mechanics, not the result. The full-size run
(PushCube, 4096 envs, 2 M steps, ViT-B/32) wants a GPU."""),
    ("code", SIZE_SWITCH),
    ("code", """\
import json
from pathlib import Path

import jax
import matplotlib.pyplot as plt
import numpy as np
from IPython.display import Image, Markdown, display

from rzjax import plots
from rzjax.clip import WeightsUnavailableError
from rzjax.ppo_config import ppo_config
from rzjax.reward import RewardZeroConfig
from rzjax.train import latest_checkpoint, load_reward_model, make_env, train_one

OUT = Path(os.environ.get("RZJAX_NOTEBOOK_OUT", "notebook_outputs")) / "03_training"
OUT.mkdir(parents=True, exist_ok=True)"""),
    ("md", """\
## Task, PPO budget and reward model

`ppo_config(task, **overrides)` starts from ManiSkill's PPO baseline for the task
(`rzjax/ppo_config.py`). `RewardZeroConfig()` holds the paper's shaping values (CLIP-direct
α = 0.7, β = 0.1, τ = 0.7, k = 10, potential recomputed every step)."""),
    ("code", """\
if SMALL:
    from rzjax.reward.toy import PointMass

    TASK = "point_mass"
    env = PointMass(physics="euler")  # same dynamics, analytic integrator: compiles in seconds
    ppo = ppo_config(TASK, num_timesteps=1920, num_envs=16, num_minibatches=4, batch_size=4,
                     unroll_length=10, num_updates_per_batch=2, num_evals=4, num_eval_envs=8,
                     policy_hidden=(32, 32), value_hidden=(32, 32))
    CLIP_NAME, FINAL_EVAL_ENVS, VIDEO_HW = "tiny-random", 8, 64
else:
    TASK = "push_cube"
    env = make_env(TASK)
    ppo = ppo_config(TASK)  # 4096 envs, unroll 4, 2M env steps
    CLIP_NAME, FINAL_EVAL_ENVS, VIDEO_HW = "ViT-B-32", 64, 224

try:
    clip, clip_label = load_reward_model(CLIP_NAME)
except WeightsUnavailableError as err:
    print(err)
    clip, clip_label = load_reward_model("tiny-random")
if clip.config.random_fixture:
    display(Markdown({WARNING} % clip_label))
rz = RewardZeroConfig()
print(f"task {TASK}: goal {env.goal!r}; {ppo.num_envs} envs, {ppo.num_timesteps} env steps, "
      f"{ppo.env_steps_per_update} env steps per PPO update; reward model: {clip_label}")"""
     .replace("{WARNING}", RANDOM_WARNING)),
    ("md", """\
## Train both variants

Each run writes `metrics.csv`, TensorBoard logs, checkpoints, `final.json` and its own
`learning_curves.png` / `training_dynamics.png` under its folder. Evaluation follows ManiSkill:
deterministic policy, full episodes, `success_once` (ever succeeded), `success_at_end` and the
dense return."""),
    ("code", """\
MODES = ("dense", "dense+zero")
results = {}
for mode in MODES:
    results[mode] = train_one(
        TASK, mode, ppo, rz, clip, seed=0, out_dir=str(OUT / mode.replace("+", "_")),
        label=clip_label, env=env, final_eval_envs=FINAL_EVAL_ENVS, show_progress=not SMALL)"""),
    ("code", """\
rows = ["| reward | success_once | success_at_end | dense return | wall (s) |",
        "|---|---|---|---|---|"]
for mode in MODES:
    f = results[mode]["final"]
    rows.append(f"| {mode} | {f['success_once']:.2f} | {f['success_at_end']:.2f} | "
                f"{f['return']:.2f} ± {f['return_std']:.2f} | {f['wall_s']:.0f} |")
display(Markdown(f"Final evaluation ({FINAL_EVAL_ENVS} envs, reward model {clip_label}):\\n\\n"
                 + "\\n".join(rows)))"""),
    ("md", """\
## Learning curves and training dynamics

`rzjax.plots.plot_compare` draws one panel per metric with a mean ± std band per variant (here
one seed each; pass several runs per variant for real bands). The second figure shows the
Reward-Zero terms the wrapper logs for training episodes: the env's own reward, the Reward-Zero
reward R, the potential Φ and the completion-bonus activation σ(k(Φ − τ))."""),
    ("code", """\
compare_png = plots.plot_compare({m: [results[m]["rows"]] for m in MODES}, str(OUT / "compare.png"),
                                 f"{TASK}: dense vs dense+zero ({clip_label})")
display(Image(filename=compare_png))"""),
    ("code", """\
# rzjax.plots switches matplotlib to the Agg backend to write its PNGs; back to inline figures.
%matplotlib inline
zrows = results["dense+zero"]["rows"]
keys = ["episode/reward/env", "episode/reward/zero", "episode/potential", "episode/activation",
        "training/policy_loss", "training/v_loss", "training/kl_mean", "training/entropy_loss"]
keys = [k for k in keys if any(k in r for r in zrows)]
fig, axes = plt.subplots(2, (len(keys) + 1) // 2, figsize=(14, 5.5), squeeze=False)
for ax, key in zip(axes.flat, keys, strict=False):
    for mode in MODES:
        pts = [(r["step"], r[key]) for r in results[mode]["rows"] if key in r]
        if pts:
            x, y = zip(*pts, strict=True)
            ax.plot(x, y, marker="o", ms=3, label=mode)
    ax.set_title(key, fontsize=9)
    ax.set_xlabel("env steps", fontsize=8)
    ax.tick_params(labelsize=7)
for ax in list(axes.flat)[len(keys):]:
    ax.axis("off")
axes.flat[0].legend(fontsize=8)
fig.suptitle("training dynamics (episode sums of the logged reward terms, PPO losses)", fontsize=10)
fig.tight_layout()
fig.savefig(OUT / "dynamics.png", dpi=100)
plt.show()"""),
    ("md", """\
## A video of the trained policy

Load the newest checkpoint of the dense + Reward-Zero run with Brax's checkpoint helpers, roll
out the deterministic policy for one episode (`lax.scan`, rendering inside the scan) and write
it with `rzjax.render.write_video` (GIF here; `.mp4` works too)."""),
    ("code", """\
from brax.training import checkpoint as brax_ckpt
from brax.training.acme import running_statistics
from brax.training.agents.ppo import networks as ppo_networks

from rzjax.render import write_video

ckpt, ckpt_step = latest_checkpoint(str(OUT / "dense_zero" / "checkpoints"))
# The same networks train_one builds (brax 0.14.2's checkpoint.load_config cannot read back
# the config it saved, so the network is rebuilt from the PPO config instead).
normalize = running_statistics.normalize if ppo.normalize_observations else (lambda x, _: x)
network = ppo_networks.make_ppo_networks(
    env.observation_size, env.action_size, preprocess_observations_fn=normalize,
    policy_hidden_layer_sizes=ppo.policy_hidden, value_hidden_layer_sizes=ppo.value_hidden)
policy = ppo_networks.make_inference_fn(network)(brax_ckpt.load(ckpt), deterministic=True)
render = env.render_fn(VIDEO_HW, VIDEO_HW)


@jax.jit
def episode(key):
    state = env.reset(key)

    def body(s, k):
        action, _ = policy(s.obs, k)
        s = env.step(s, action)
        return s, (render(s.pipeline_state), s.metrics["success"], s.reward)

    keys = jax.random.split(key, env.episode_length)
    _, (frames, success, reward) = jax.lax.scan(body, state, keys)
    return render(state.pipeline_state)[None], frames, success, reward


first, frames, success, reward = episode(jax.random.PRNGKey(123))
frames = np.concatenate([np.asarray(first), np.asarray(frames)])
video = write_video(frames, OUT / "trained_policy.gif", fps=20)
print(f"checkpoint step {ckpt_step}: return {float(reward.sum()):.2f}, "
      f"success {'yes' if bool(success.any()) else 'no'}; {len(frames)} frames -> {video}")
display(Image(filename=str(video)))"""),
    ("md", """\
With `SMALL` the policy has seen a few thousand env steps and a random-weight "CLIP", so it does
not solve anything; the point is that the whole loop (train → checkpoint → reload → render)
runs. For the real comparison run the full-size configuration on a GPU, with several seeds."""),
]

# ---------------------------------------------------------------------------------------------
NB04 = [
    ("md", """\
# Reward-Zero in your own Brax env

`RewardZeroWrapper` adds the Reward-Zero reward to **any** batched Brax env that can render its
state. Here we define a small MJX env that is not part of rzjax — a red ball pushed over a floor
towards a green target, written from an MJCF string — give it a camera render function built
with `rzjax.render`, wrap it, step it and look at the reward terms the wrapper puts in
`state.metrics`.

What the wrapper needs from your env:

* a Brax `Env` (`reset`, `step`, `observation_size`, `action_size`), wrapped in Brax's
  `VmapWrapper` first (the wrapper decides once per batch whether to render and run CLIP);
* a goal sentence;
* frames: a pure `render_fn(pipeline_state) -> uint8[H, W, 3]`, **or** a
  `render_fn(height, width)` method on the env returning one (rzjax tasks have it; that is also
  what `rzjax.train` uses), **or** `camera=` naming an MJCF camera of `env.mj_model`."""),
    ("code", SIZE_SWITCH),
    ("code", """\
import jax
import jax.numpy as jnp
import matplotlib.pyplot as plt
import mujoco
import numpy as np
from brax.envs.base import Env, State
from brax.envs.wrappers.training import VmapWrapper
from IPython.display import Markdown, display
from mujoco import mjx

from rzjax import render as rzr
from rzjax.reward import METRIC_KEYS, RewardZeroConfig, RewardZeroWrapper, make_wrap_env_fn"""),
    ("md", """\
## An MJX env from an MJCF string

Two slide joints move the ball in x and y; contacts are disabled (the ball glides at a fixed
height), so the physics compiles quickly. The observation is position, velocity and target;
the dense reward is 1 − tanh(5 · distance)."""),
    ("code", '''\
XML = """
<mujoco model="ball_to_target">
  <option timestep="0.01" gravity="0 0 0"><flag contact="disable"/></option>
  <worldbody>
    <light name="sun" pos="0 -0.3 1.5" dir="0 0.2 -1" castshadow="true"/>
    <camera name="top" pos="0 -0.3 0.65" xyaxes="1 0 0 0 0.906 0.423" fovy="45"/>
    <geom name="floor" type="plane" size="0.4 0.4 0.01" rgba="0.75 0.75 0.78 1"/>
    <geom name="target" type="cylinder" size="0.08 0.002" pos="0.15 0.1 0.002"
          rgba="0.1 0.75 0.2 1"/>
    <body name="ball" pos="0 0 0.05">
      <joint name="x" type="slide" axis="1 0 0" damping="1"/>
      <joint name="y" type="slide" axis="0 1 0" damping="1"/>
      <geom name="ball" type="sphere" size="0.05" mass="0.2" rgba="0.85 0.1 0.1 1"/>
    </body>
  </worldbody>
  <actuator>
    <motor joint="x" ctrlrange="-1 1"/>
    <motor joint="y" ctrlrange="-1 1"/>
  </actuator>
</mujoco>
"""


class BallToTarget(Env):
    """Push the ball onto the target (a plain Brax env on MJX; not an rzjax task)."""

    goal = "The red ball is on the green target"

    def __init__(self, n_substeps: int = 5):
        self.mj_model = mujoco.MjModel.from_xml_string(XML)
        self._model = mjx.put_model(self.mj_model)
        self._target = jnp.asarray(self.mj_model.geom("target").pos[:2], jnp.float32)
        self._n_substeps = n_substeps

    @property
    def observation_size(self):
        return 6

    @property
    def action_size(self):
        return 2

    @property
    def backend(self):
        return "mjx"

    def _obs(self, data):
        return jnp.concatenate([data.qpos, data.qvel, self._target])

    def _dist(self, data):
        return jnp.linalg.norm(data.qpos - self._target)

    def reset(self, rng):
        qpos = jax.random.uniform(rng, (2,), minval=-0.2, maxval=0.0)
        data = mjx.forward(self._model, mjx.make_data(self._model).replace(qpos=qpos))
        zero = jnp.zeros(())
        metrics = {"success": zero, "reward/dist": zero}
        return State(data, self._obs(data), zero, zero, metrics)

    def step(self, state, action):
        data = state.pipeline_state.replace(ctrl=jnp.clip(action, -1.0, 1.0))
        data = jax.lax.fori_loop(0, self._n_substeps, lambda _, d: mjx.step(self._model, d), data)
        dist = self._dist(data)
        reward = 1.0 - jnp.tanh(5.0 * dist)
        success = (dist < 0.05).astype(jnp.float32)
        metrics = {"success": success, "reward/dist": reward}
        return state.replace(pipeline_state=data, obs=self._obs(data), reward=reward,
                             done=success, metrics=metrics)

    def render_fn(self, height, width):
        """The protocol rzjax.train / make_wrap_env_fn look for: (H, W) -> pure renderer."""
        scene = rzr.build_scene(self.mj_model)  # host, once: static geometry, lights
        return lambda data: rzr.render(scene, data, "top", height, width)


env = BallToTarget()
print("goal:", env.goal)'''),
    ("md", """\
## A reward model and the wrapper

The frames fed to CLIP are rendered at `RewardZeroConfig.resolution` (default: the CLIP
model's input size). `RewardZeroConfig` also chooses the potential (`clip_direct`, `vlmrm`,
`caption`, or `oracle` = your env's own `progress(state)`), the shaping constants and how often
Φ is recomputed (`interval`)."""),
    ("code", LOAD_CLIP + '''

NUM_ENVS = 4 if SMALL else 64
RES = 32 if SMALL else clip_model.config.image_size
config = RewardZeroConfig(resolution=RES)  # paper defaults otherwise: alpha 0.7, beta 0.1, ...
render_fn = env.render_fn(RES, RES)        # pure: mjx.Data -> uint8[RES, RES, 3]

venv = VmapWrapper(env)
rz_env = RewardZeroWrapper(venv, goal=env.goal, clip=clip_model, render_fn=render_fn,
                           config=config)
print("reward model:", rz_env.model_name)
print("metrics the wrapper adds:", METRIC_KEYS)'''),
    ("md", """\
## Take a few steps

A proportional controller drives every ball to the target. `reward` is the env's reward plus
w · R (mode `dense+zero`); the parts are in `state.metrics`."""),
    ("code", """\
reset = jax.jit(rz_env.reset)
step = jax.jit(rz_env.step)
target = env._target


def controller(state):
    return jnp.clip(8.0 * (target - state.pipeline_state.qpos), -1.0, 1.0)


state = reset(jax.random.split(jax.random.PRNGKey(0), NUM_ENVS))
log = [state.metrics | {"reward": state.reward}]
for _ in range(12 if SMALL else 40):
    state = step(state, controller(state))
    log.append(state.metrics | {"reward": state.reward})
log = {k: np.stack([np.asarray(m[k]) for m in log]) for k in log[0]}  # each [T+1, NUM_ENVS]

cols = ["reward", "reward/env", "reward/zero", "potential", "activation", "reward/dist", "success"]
rows = ["| step | " + " | ".join(cols) + " |", "|" + "---|" * (len(cols) + 1)]
for t in range(len(log["reward"])):
    rows.append(f"| {t} | " + " | ".join(f"{log[c][t, 0]:.4f}" for c in cols) + " |")
display(Markdown("`state.metrics` of env 0 (step 0 = reset):\\n\\n" + "\\n".join(rows)))"""),
    ("code", """\
n_show = min(NUM_ENVS, 4)
frames = np.asarray(jax.jit(jax.vmap(render_fn))(state.pipeline_state))[:n_show]
fig, axes = plt.subplots(1, 2 + n_show, figsize=(14, 2.8),
                         gridspec_kw={"width_ratios": [3, 3] + [1] * n_show})
steps = np.arange(len(log["reward"]))
for key in ("reward/env", "reward/zero"):
    axes[0].plot(steps, log[key][:, 0], marker=".", label=key)
axes[0].set_title("reward terms (env 0)", fontsize=9)
axes[0].legend(fontsize=7)
axes[1].plot(steps, log["potential"], lw=1)
axes[1].set_title("potential Φ, every env", fontsize=9)
for ax, frame in zip(axes[2:], frames, strict=False):
    ax.imshow(frame)
    ax.axis("off")
axes[2].set_title(f"final frames ({RES} px)", fontsize=8, loc="left")
fig.tight_layout()
plt.show()"""),
    ("md", """\
## Training with it

For PPO, `make_wrap_env_fn` builds Brax's `wrap_env_fn` (Vmap → Episode → RewardZero →
AutoReset) and encodes the goal text once. Because `BallToTarget` has a
`render_fn(height, width)` method, nothing else is needed:

```python
from brax.training.agents.ppo import train as ppo
make_policy, params, _ = ppo.train(env, num_timesteps=..., episode_length=50,
                                   wrap_env_fn=wrap_env_fn, ...)
```

(`rzjax.train.train_one(..., env=env)` does the same with logging, evaluation and checkpoints;
see `03_training.ipynb`.) Below we only build the stack and trace its reset, which checks the
wiring without compiling."""),
    ("code", """\
wrap_env_fn = make_wrap_env_fn(env, goal=env.goal, clip=clip_model, config=config)
train_env = wrap_env_fn(env, episode_length=50)
shapes = jax.eval_shape(train_env.reset, jax.random.split(jax.random.PRNGKey(0), NUM_ENVS))
print(type(train_env).__name__, "->", type(train_env.env).__name__)
print("metrics:", sorted(shapes.metrics))"""),
]

NOTEBOOKS = {
    "01_quickstart.ipynb": NB01,
    "02_completion_sense.ipynb": NB02,
    "03_training.ipynb": NB03,
    "04_reward_in_your_brax_env.ipynb": NB04,
}


def build(name: str, cells: list[tuple[str, str]]) -> nbformat.NotebookNode:
    """One notebook with deterministic cell ids, no outputs and a python3 kernelspec."""
    nb = nbformat.v4.new_notebook()
    nb.metadata = {
        "kernelspec": {"display_name": "Python 3", "language": "python", "name": "python3"},
        "language_info": {"name": "python"},
    }
    stem = name.split("_")[0]
    for i, (kind, src) in enumerate(cells):
        maker = nbformat.v4.new_markdown_cell if kind == "md" else nbformat.v4.new_code_cell
        cell = maker(src)
        cell.id = f"nb{stem}-{i:02d}"
        nb.cells.append(cell)
    nbformat.validate(nb)
    return nb


def render(name: str) -> str:
    """The JSON text of notebook ``name`` as stored in git."""
    return nbformat.writes(build(name, NOTEBOOKS[name])) + "\n"


def main(argv: list[str]) -> int:
    """Write the notebooks, or with --check report the ones that are out of date."""
    stale = []
    for name in NOTEBOOKS:
        path = HERE / name
        text = render(name)
        if "--check" in argv:
            if not path.is_file() or path.read_text() != text:
                stale.append(name)
        else:
            path.write_text(text)
            print("wrote", path)
    if stale:
        print("out of date (run python notebooks/_build.py):", ", ".join(stale))
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
