"""The Franka Panda of the four table tasks (push_cube, stack_cube, peg_insertion, open_drawer).

* ``robot`` — ManiSkill's Panda constants, its model indices and the pure-JAX
  ``pd_joint_delta_pos`` controller and IK step;
* ``mjcf`` — building its model (example-robot-data URDF -> MjSpec -> cached MJCF);
* ``task`` — ``PandaTask``, the base class of the four tasks;
* ``cartesian`` — the rate-limited Cartesian step every scripted Panda oracle acts through;
* ``grasp`` — contact forces and ManiSkill's ``is_grasping`` test;
* ``pose`` — rotation and pose maths of the tasks and their oracles.
"""
