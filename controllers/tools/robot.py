"""A robot file's model and its transmission modes.

``python -m controllers.tools.robot ROBOT_FILE [--modes]`` prints the tip at
q = 0, the reflected rotor inertias and, with ``--modes``, the undamped
transmission modes at each of the file's postures (the figures the chosen
cable stiffnesses are argued from).
"""

from __future__ import annotations

import argparse

import numpy as np

from ..dynamics.arm_dynamics import transmission_modes
from ..dynamics.robot import load_robot


def main(argv: list[str] | None = None, prog: str = "python -m controllers.tools.robot") -> None:
    """Print a robot file's model and, with ``--modes``, its transmission modes.

    ``prog``: the name the help gives (``cosim robot`` runs it too).
    """
    p = argparse.ArgumentParser(prog=prog, description=__doc__.split("\n")[0])
    p.add_argument("robot_file")
    p.add_argument("--modes", action="store_true", help="transmission mode frequencies at the postures")
    args = p.parse_args(argv)
    try:
        model = load_robot(args.robot_file)
    except (OSError, ValueError) as exc:
        p.exit(2, f"error: {args.robot_file}: {exc}\n")
    print(f"{model.name}: {model.dof} joints, tip at q=0: {np.round(model.tip_position(np.zeros(model.dof)), 4)}")
    print("reflected rotor inertia diagonal:", np.round(np.diag(model.reflected_rotor_inertia()), 4))
    if args.modes:
        k = np.array(model.data["transmission"]["cable_stiffness"], dtype=float)
        for name, q in model.data.get("postures", {}).items():
            f = transmission_modes(model, np.array(q, dtype=float), k)
            print(f"transmission modes at {name} {q}: {np.round(f, 1)} Hz")


if __name__ == "__main__":
    main()
