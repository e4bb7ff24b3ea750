"""The robot-dynamics library: mathematics, no blocks.

- ``spatial``: spatial vector algebra (appendix A);
- ``robot``, ``robot_files``: the nominal DH model from a robot file, found by plant name;
- ``tree``: kinematic trees (parents, joint types, frames, parameters);
- ``kinematics``: tip pose, Jacobian and its derivative;
- ``closed_forms``: H, C and G of eqs. 14-16 and a spatial RNEA;
- ``arm_dynamics``: a DH model's mass matrix, forward dynamics, energies, transmission modes;
- ``slotine_li``: the Slotine-Li law by the O(n) recursion of Table 1 (the numpy reference);
- ``compiled``: the same pass compiled with numba (what the blocks run);
- ``parameters``: base parameters (section 2.3), by the rules and numerically;
- ``physical``: physically consistent estimates (pseudo-inertias, mirror descent);
- ``urdf``: a URDF arm as a robot file;
- ``pinocchio_model``: the same robot in Pinocchio, the tests' oracle.
"""
