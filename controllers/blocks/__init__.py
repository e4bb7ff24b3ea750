"""The control blocks a study wires (registered as ``adaptive_cosim.blocks``).

- ``trajectories``: joint references (``JointSine``);
- ``sensing``: the I/O processor, resolvers to joint angles and velocities (``JointSensing``);
- ``pd``: the paper's P.D. baseline (``JointPD``);
- ``adaptive``: the adaptive controller at the paper's rates (``JointReference``,
  ``AdaptiveFeedforward``, ``SlidingVariable``, ``SlidingPD``);
- ``cartesian``: Cartesian references, redundancy and the IK filter (section 3);
- ``impedance``: adaptive impedance in contact (eqs. 38-39);
- ``tasks``: null-space objectives for ``CartesianReference``;
- ``transmission``: joint torques to motor commands (``JointToMotor``).
"""
