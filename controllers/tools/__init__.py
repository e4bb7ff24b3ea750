"""Command-line tools, each run as ``python -m controllers.tools.NAME --help``.

- ``tune_pd``: the highest stable P.D. gain of a study, by analysis and by simulation;
- ``parameters``: a robot's base parameters (section 2.3), by the rules and numerically;
- ``robot``: a robot file's model and its transmission modes;
- ``urdf``: a URDF arm as a robot file and plant folder;
- ``bench``: the compiled Table-1 tick against Pinocchio, measured in the same run.
"""
