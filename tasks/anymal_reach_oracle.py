"""Scripted ANYmal C walking gait for AnymalC-Reach (pure JAX, through the task's action space).

A four-beat gait with 50 % duty: phase offsets LF 0, RF 1/2, LH 3/4, RH 1/4, and each leg
swings during the first half of its cycle, so swings start in the order LF, LH, RF, RH a
quarter period apart and two legs are always on the ground. Each leg follows open-loop
sinusoids around the standing pose: the hip (HFE) sweeps the foot fore-aft by ``stride``, the
knee (KFE) lifts it during the swing half (with a small HFE compensation), and the HAA joint
places it sideways.
Feedback from the true state steers it:

* heading: ``turn = clip(k_yaw * heading_error - k_yaw_rate * w_z, -1, 1)`` changes left and
  right strides in opposite directions (skid steering) and adds a small sideways placement;
* speed: the stride shrinks near the goal and when the goal is not ahead;
* pitch: a pitch-rate term extends the front legs and retracts the hind legs.

The joint targets are turned into ``pd_joint_delta_pos`` actions by
``a = clip(gain (q_target - q) / 0.225 - damping qdot, -1, 1)``, so the oracle uses exactly the
task's action interface (deltas from the measured qpos).

Parameters come from a random search over gait and steering constants on CPU MuJoCo with the
same model and solver (scored on 16 goals, then checked on 100 more and with 0.01 s / 0.0125 s
steps and 3-10 solver iterations). In MJX (jit + vmap, CPU) it succeeded on 100 / 100 random
goals (seeds ``split(PRNGKey(0), 100)``), first success after 79 control steps on average and
95 at most, of the 200 allowed; no falls, no NaN.
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np

from rzjax.tasks import anymal
from rzjax.tasks.base import Oracle, State

__all__ = ["GaitParams", "gait_action", "oracle"]

# Foot displacement per radian at the standing pose (from forward kinematics): HFE moves the
# foot 0.519 m/rad fore-aft, HAA 0.512 m/rad sideways.
_HFE_M_PER_RAD = 0.519
_HAA_M_PER_RAD = 0.512
# numpy, not jnp: a jnp array made at import would start JAX's backends (and claim a GPU)
_FRONT = np.array([1.0, 1.0, -1.0, -1.0], np.float32)  # legs in anymal.LEGS order: LF, RF, LH, RH
_LEFT = np.array([1.0, -1.0, 1.0, -1.0], np.float32)
_PHASE = np.array([0.0, 0.5, 0.75, 0.25], np.float32)


@dataclasses.dataclass(frozen=True)
class GaitParams:
    """Gait and steering constants (tuned; see the module docstring)."""

    period: float = 0.5  # s per gait cycle
    stride: float = 0.128  # m, fore-aft foot amplitude
    lift: float = 0.288  # rad of knee flexion at mid-swing
    lift_power: float = 3.0  # sharpness of the swing lift profile
    hip_comp: float = 0.034  # HFE per knee flexion during the lift
    gain: float = 1.0  # P gain on the joint error, in units of the PD's kp
    damping: float = 0.06  # action units per rad/s of joint velocity
    k_yaw: float = 1.36
    k_yaw_rate: float = 0.222
    turn_stride: float = 0.065  # m of differential stride at full turn
    turn_side: float = 0.003  # m of sideways placement at full turn
    k_lateral: float = 0.024  # m of sideways placement per m of lateral goal offset
    max_lateral: float = 0.015
    slow_radius: float = 0.407  # m; the stride shrinks inside this distance
    heading_power: float = 2.0
    k_pitch_rate: float = 0.09


def _yaw_roll_pitch(quat: jax.Array) -> tuple[jax.Array, jax.Array, jax.Array]:
    w, x, y, z = quat[0], quat[1], quat[2], quat[3]
    yaw = jnp.arctan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
    return yaw, jnp.arctan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y)), jnp.arcsin(
        jnp.clip(2 * (w * y - z * x), -1.0, 1.0)
    )


def gait_action(
    p: GaitParams, t: jax.Array, qpos: jax.Array, qvel: jax.Array, joint_q: jax.Array,
    joint_v: jax.Array, goal_xy: jax.Array, action_scale: float = 0.225,
) -> jax.Array:  # fmt: skip
    """The 12-D action at time ``t`` (s) for the robot state and goal (pure)."""
    quat = qpos[3:7] / jnp.linalg.norm(qpos[3:7])
    yaw, _, _ = _yaw_roll_pitch(quat)
    w_body = qvel[3:6]
    vec = goal_xy - qpos[:2]
    dist = jnp.linalg.norm(vec)
    err = jnp.arctan2(vec[1], vec[0]) - yaw
    err = jnp.arctan2(jnp.sin(err), jnp.cos(err))
    lateral = -jnp.sin(yaw) * vec[0] + jnp.cos(yaw) * vec[1]
    turn = jnp.clip(p.k_yaw * err - p.k_yaw_rate * w_body[2], -1.0, 1.0)
    ahead = jnp.clip(jnp.cos(err), 0.0, 1.0) ** p.heading_power
    fwd = jnp.clip(dist / p.slow_radius, 0.3, 1.0) * ahead
    ax = p.stride * fwd - _LEFT * p.turn_stride * turn
    ay = p.turn_side * turn * _FRONT + jnp.clip(p.k_lateral * lateral, -p.max_lateral,
                                                p.max_lateral)  # fmt: skip
    ext = p.k_pitch_rate * w_body[1] * _FRONT

    phase = jnp.mod(t / p.period + _PHASE, 1.0)
    c = jnp.cos(2 * jnp.pi * phase)
    lift = p.lift * jnp.maximum(jnp.sin(2 * jnp.pi * phase), 0.0) ** p.lift_power - ext
    haa = -ay * c / _HAA_M_PER_RAD
    hfe = ax * c / _HFE_M_PER_RAD + p.hip_comp * _FRONT * lift
    kfe = -_FRONT * lift
    target = jnp.asarray(anymal.STANDING_QPOS) + jnp.concatenate([haa, hfe, kfe])
    a = p.gain * (target - joint_q) / action_scale - p.damping * joint_v
    return jnp.clip(a, -1.0, 1.0).astype(jnp.float32)


def oracle(task, params: GaitParams = GaitParams()) -> Oracle:
    """The oracle of an ``AnymalReach`` task; its state is the control-step counter."""
    jq, jv = jnp.asarray(task.joint_qpos), jnp.asarray(task.joint_dof)
    dt, scale = task.dt, task.config.action_scale

    def init(state: State) -> jax.Array:
        del state
        return jnp.int32(0)

    def act(ostate: jax.Array, state: State) -> tuple[jax.Array, jax.Array]:
        data = state.pipeline_state
        action = gait_action(params, ostate * dt, data.qpos, data.qvel, data.qpos[jq],
                             data.qvel[jv], task.goal_xy(data), scale)  # fmt: skip
        return action, ostate + 1

    return Oracle(init, act)
