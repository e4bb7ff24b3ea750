"""A robot's base parameters (section 2.3): the rules' count beside the numerical rank.

``python -m controllers.tools.parameters ROBOT_FILE [--json] [--no-rotors]``
prints the base parameters with their grouping (``controllers.dynamics.parameters``).
"""

from __future__ import annotations

import argparse
import json
from dataclasses import replace

import numpy as np

from cosim.errors import InputError

from ..dynamics.parameters import summary
from ..dynamics.robot_files import find_robot
from ..dynamics.tree import from_robot


def _verdict(result: dict) -> str:
    """Whether the rules' set is the one used, checked by the torques (not by its count alone)."""
    mismatch = f"torque mismatch {result['torque_mismatch']:.1e} at random states"
    if result["source"] == "rules":
        return f"the rules' set, verified ({mismatch})"
    return (
        f"the rules' set ({result['rules_count']} parameters, columns of rank {result['rules_rank']}) fails: "
        f"its torques are off by {result['rules_torque_mismatch']:.3g} of the full parameters'; using the "
        f"numerical set (QR), verified ({mismatch})"
    )


def main(argv: list[str] | None = None, prog: str = "python -m controllers.tools.parameters") -> dict:
    """Print a robot file's base parameters, their count and the numerical rank.

    ``prog``: the name the help gives (``cosim parameters`` runs it too).
    """
    p = argparse.ArgumentParser(prog=prog, description=__doc__.split("\n")[0])
    p.add_argument("robot_file", help="a robot file, or a plant name such as wam4")
    p.add_argument("--json", action="store_true")
    p.add_argument("--no-rotors", action="store_true", help="leave the rotor inertias out")
    args = p.parse_args(argv)
    try:
        tree = from_robot(find_robot(args.robot_file))
    except InputError as exc:
        p.exit(2, f"error: {exc}\n")
    if args.no_rotors:
        tree = replace(tree, rotor_map=np.zeros((0, tree.n)), rotor_inertia=np.zeros(0))
    result = summary(tree)
    if args.json:
        print(json.dumps(result, indent=2))
        return result
    print(
        f"{args.robot_file}: {result['count']} base parameters = {result['inertial']} inertial "
        f"(links{'' if args.no_rotors else ' and rotors'}) + {result['friction']} friction; "
        f"numerical rank {result['numerical_rank']}; {_verdict(result)}"
    )
    for item in result["parameters"]:
        print(f"  {item['name']:<8} = {item['expression']}")
    return result


if __name__ == "__main__":
    main()
