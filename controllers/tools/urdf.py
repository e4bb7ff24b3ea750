"""A URDF arm as a robot file and plant folder (``controllers.dynamics.urdf``).

``python -m controllers.tools.urdf ARM.urdf --tip LINK --name NAME --out DIR``
(or an example-robot-data arm by name: ``panda``, ``ur5``) writes
``DIR/robot.toml`` and ``DIR/fmu.toml``; ``cosim fmu build DIR`` builds it.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from ..dynamics.urdf import ARMATURE_RATIO, EXAMPLE_ARMS, example_robot_urdf, robot_tables, write_plant


def main(argv: list[str] | None = None, prog: str = "python -m controllers.tools.urdf") -> None:
    """Convert a URDF arm and write its plant folder.

    ``prog``: the name the help gives (``cosim urdf`` runs it too).
    """
    parser = argparse.ArgumentParser(prog=prog, description=__doc__.split("\n")[0])
    parser.add_argument(
        "urdf", help=f"a URDF file, or the name of an example-robot-data arm ({', '.join(sorted(EXAMPLE_ARMS))})"
    )
    parser.add_argument("--tip", help="the last link of the arm (e.g. panda_hand_tcp, tool0)")
    parser.add_argument("--name", help="plant name, a C identifier (default: the example's name)")
    parser.add_argument("--out", type=Path, required=True, help="plant folder to write (robot.toml, fmu.toml)")
    parser.add_argument("--gear", type=float, default=100.0, help="motor gear ratio per joint (default 100)")
    parser.add_argument(
        "--armature-ratio",
        type=float,
        default=ARMATURE_RATIO,
        help=f"reflected rotor inertia over the link inertia each joint sees at home (default {ARMATURE_RATIO})",
    )
    parser.add_argument(
        "--rotor-inertia", type=float, help="one rotor inertia for every motor (kg m^2) instead of the scaled ones"
    )
    args = parser.parse_args(argv)
    if args.urdf in EXAMPLE_ARMS:
        try:
            urdf, tip = example_robot_urdf(args.urdf)
        except ValueError as exc:
            raise SystemExit(f"error: {exc}") from None
        args.name, args.tip = args.name or args.urdf, args.tip or tip
        args.urdf = urdf
    else:
        args.urdf = Path(args.urdf)
        if not args.urdf.is_file():
            raise SystemExit(f"error: no URDF file {args.urdf} (nor an example arm: {sorted(EXAMPLE_ARMS)})")
        if not args.tip or not args.name:
            raise SystemExit("error: --tip and --name are required with a URDF file")
    if not args.name.isidentifier():
        raise SystemExit(f"error: --name {args.name!r} must be an identifier")
    try:
        tables = robot_tables(
            args.urdf,
            args.tip,
            args.name,
            gear=args.gear,
            rotor_inertia=args.rotor_inertia,
            armature_ratio=args.armature_ratio,
        )
    except ValueError as exc:
        raise SystemExit(f"error: {args.urdf}: {exc}") from None
    write_plant(tables, args.out, args.name, args.urdf.name)
    print(f"{args.out / 'robot.toml'}: {tables['robot']['dof']} joints; build with: cosim fmu build {args.out}")


if __name__ == "__main__":
    main()
