"""Scripted OpenCabinetDrawer solver: reach the handle from the front, grasp it, pull it open.

Pure JAX through the task's own 8-D action. Phases: 0 pre-grasp 8 cm in front of the handle
(gripper pointing into the cabinet, fingers closing horizontally around the vertical bar),
1 approach, 2 close, 3 pull along the slide axis to 85 % of the travel, 4 hold still.
"""

from __future__ import annotations

import jax.numpy as jnp

from rzjax.tasks.base import Oracle
from rzjax.tasks.oracle_utils import mat_to_rotvec, pose_step_action

PRE_GRASP = 0.08
PULL_FRACTION = 0.85
GRIP_CLOSED = -0.5
# (max steps, max TCP metres per step) of each phase
PHASE_LIMITS = ((40, 0.05), (12, 0.03), (5, 0.01), (45, 0.02), (1000, 0.02))


def oracle(task) -> Oracle:
    """The scripted solver of an ``OpenDrawer`` task instance."""
    travel = task.config.drawer_travel

    def init(state):
        return {"phase": jnp.int32(0), "t": jnp.int32(0)}

    def act(ostate, state):
        data = state.pipeline_state
        s = task.drawer_state(data)
        tcp_mat = data.site_xmat[task.idx.tcp_site].reshape(3, 3)
        phase, t = ostate["phase"], ostate["t"]
        slide = s["slide_dir"]
        # TCP z into the cabinet, closing axis (TCP y) horizontal across the vertical bar. Of
        # the two signs only this one is reachable from the rest pose without the damped
        # least-squares path running into the wrist limits (checked offline over the ranges).
        z = -slide
        y = jnp.cross(slide, jnp.array([0.0, 0.0, 1.0]))
        grasp_mat = jnp.stack([jnp.cross(y, z), y, z], axis=1)
        closed_handle = s["handle_pos"] - s["q"] * slide
        targets = jnp.stack([
            s["handle_pos"] + PRE_GRASP * slide,
            s["handle_pos"],
            s["handle_pos"],
            closed_handle + PULL_FRACTION * travel * slide,
            closed_handle + PULL_FRACTION * travel * slide,
        ])
        # Squeeze gently (finger target 2.5 mm inside the bar's faces): MJX contacts give way
        # under the full 30 N PD push of a -1 command.
        grip = jnp.where(phase >= 2, GRIP_CLOSED, 1.0)
        max_dp = jnp.asarray([lim[1] for lim in PHASE_LIMITS])[phase]
        action = pose_step_action(task.mjx_model, data, task.idx, targets[phase], grasp_mat,
                                  grip, max_dp=max_dp, max_dr=0.3)
        err = jnp.linalg.norm(targets[phase] - s["tcp_pos"])
        rot_err = jnp.linalg.norm(mat_to_rotvec(grasp_mat @ tcp_mat.T))
        done = jnp.stack([
            (err < 0.03) & (rot_err < 0.2),
            err < 0.004,
            t >= 4,
            s["q"] >= (PULL_FRACTION - 0.03) * travel,
            jnp.array(False),
        ])[phase]
        limit = jnp.asarray([lim[0] for lim in PHASE_LIMITS])[phase]
        advance = (done | (t >= limit)) & (phase < 4)
        new = {"phase": jnp.where(advance, phase + 1, phase),
               "t": jnp.where(advance, 0, t + 1).astype(jnp.int32)}
        return action, new

    return Oracle(init, act)
