"""Scripted OpenCabinetDrawer solver: reach the handle from the front, grasp it, pull it open.

Pure JAX through the task's own 8-D action. Phases: 0 pre-grasp a few cm out along the approach
axis, 1 approach, 2 close, 3 pull along the slide axis to 85 % of the travel, 4 hold still.

The grasp points the fingers into the cabinet *and* ``tilt`` down (fingers still closing
horizontally across the vertical bar). Why: a level approach needs the wrist (joint 6) past its
3.75 rad limit with the rest pose's roll, or a ~pi turn of joint 5 (~40 steps at the 1 rad/s
that pd_joint_delta_pos allows) with the other roll; tilted ~50 degrees the rest pose only
pitches, so the pre-grasp is reached in ~25 steps. The pull is then joint-speed bound too (joint 2
swings ~1 rad), and success needs the drawer slowed to 0.1 m/s, so the pull overshoots the 75 %
threshold and decelerates into it (in MJX the grip creeps and the drawer settles at ~0.81 of the
travel, so the pull phase usually ends on its step limit; hold is the same target). A slipped
grasp (handle away from the TCP while pulling) reopens the gripper and starts over from the
pre-grasp.
"""

from __future__ import annotations

import dataclasses

import jax.numpy as jnp

from rzjax.tasks.base import Oracle
from rzjax.tasks.panda.cartesian import cartesian_action
from rzjax.tasks.panda.pose import mat_to_rotvec

__all__ = ["DrawerOracleConfig", "oracle"]


@dataclasses.dataclass(frozen=True)
class DrawerOracleConfig:
    """Tuning of the scripted drawer solver (the defaults open the drawer in about 50 steps)."""

    tilt: float = 0.9  # rad of the approach axis below the horizontal
    pre_grasp: float = 0.06  # m back from the handle along the approach axis
    # While the TCP is still below the pre-grasp (it rises from under the cabinet), aim this far
    # further out along the slide, fading out over ``staging[1]`` m of height: rising straight
    # in, an open finger pad can catch under the bar and drag the drawer open.
    staging: tuple[float, float] = (0.04, 0.06)
    pull_fraction: float = 0.85  # of the travel; beyond 0.75 so the drawer stops past it
    grip_closed: float = -0.5  # gentle squeeze: MJX contacts give way under a -1 command
    pre_grasp_tol: tuple[float, float] = (0.04, 0.25)  # m, rad to leave the pre-grasp
    approach_tol: float = 0.012  # m
    close_steps: int = 2
    slip_dist: float = 0.04  # m between TCP and handle that counts as a lost grasp
    max_dr: float = 0.3  # rad per step
    # (max steps, max TCP metres per step) of each phase
    phase_limits: tuple[tuple[int, float], ...] = (
        (40, 0.05), (12, 0.04), (5, 0.01), (45, 0.04), (1000, 0.04))

    def __post_init__(self):
        if len(self.phase_limits) != 5:
            raise ValueError(f"phase_limits needs 5 (steps, max_dp) pairs, got "
                             f"{len(self.phase_limits)}")
        if not 0.0 <= self.tilt < 1.5:
            raise ValueError(f"tilt {self.tilt} rad must be in [0, 1.5)")
        if not 0.75 < self.pull_fraction <= 1.0:
            raise ValueError(f"pull_fraction {self.pull_fraction} must be in (0.75, 1]")
        if self.close_steps < 1:
            raise ValueError(f"close_steps {self.close_steps} must be >= 1")


def grasp_frame(slide: jnp.ndarray, tilt: float) -> jnp.ndarray:
    """TCP frame for the bar: z into the cabinet tilted down, y horizontal across the bar."""
    z = jnp.cos(tilt) * (-slide) + jnp.sin(tilt) * jnp.array([0.0, 0.0, -1.0])
    # This sign of y is the rest pose's roll (TCP y = -world y for a cabinet facing -x).
    y = jnp.cross(jnp.array([0.0, 0.0, 1.0]), slide)
    return jnp.stack([jnp.cross(y, z), y, z], axis=1)


def oracle(task, config: DrawerOracleConfig = DrawerOracleConfig()) -> Oracle:
    """The scripted solver of an ``OpenDrawer`` task instance."""
    c = config
    travel = task.config.drawer_travel
    limits = jnp.asarray([lim[0] for lim in c.phase_limits], jnp.int32)
    max_dps = jnp.asarray([lim[1] for lim in c.phase_limits], jnp.float32)

    def init(state):
        return {"phase": jnp.int32(0), "t": jnp.int32(0)}

    def act(ostate, state):
        data = state.pipeline_state
        s = task.drawer_state(data)
        tcp_mat = data.site_xmat[task.idx.tcp_site].reshape(3, 3)
        phase, t = ostate["phase"], ostate["t"]
        slide = s["slide_dir"]
        grasp_mat = grasp_frame(slide, c.tilt)
        pull_to = s["handle_pos"] + (c.pull_fraction * travel - s["q"]) * slide
        pre = s["handle_pos"] - c.pre_grasp * grasp_mat[:, 2]
        low = jnp.clip((pre[2] - s["tcp_pos"][2]) / c.staging[1], 0.0, 1.0)
        targets = jnp.stack([pre + c.staging[0] * low * slide, s["handle_pos"],
                             s["handle_pos"], pull_to, pull_to])
        grip = jnp.where(phase >= 2, c.grip_closed, 1.0)
        action = cartesian_action(task, data, targets[phase], grip, target_mat=grasp_mat,
                                  max_dp=max_dps[phase], max_dr=c.max_dr)
        err = jnp.linalg.norm(targets[phase] - s["tcp_pos"])
        rot_err = jnp.linalg.norm(mat_to_rotvec(grasp_mat @ tcp_mat.T))
        done = jnp.stack([
            (err < c.pre_grasp_tol[0]) & (rot_err < c.pre_grasp_tol[1]),
            err < c.approach_tol,
            t >= c.close_steps - 1,
            s["q"] >= (c.pull_fraction - 0.03) * travel,
            jnp.array(False),
        ])[phase]
        advance = (done | (t >= limits[phase])) & (phase < 4)
        slipped = (phase == 3) & (jnp.linalg.norm(s["handle_pos"] - s["tcp_pos"]) > c.slip_dist)
        new_phase = jnp.where(slipped, 0, jnp.where(advance, phase + 1, phase))
        new = {"phase": new_phase.astype(jnp.int32),
               "t": jnp.where(advance | slipped, 0, t + 1).astype(jnp.int32)}
        return action, new

    return Oracle(init, act)
