"""Finding a robot file by plant name, for blocks configured from a study."""

from __future__ import annotations

import tomllib
from functools import cache
from pathlib import Path

from cosim.errors import InputError

from .robot import RobotModel, load_robot


def robot_file(name_or_path: str | Path) -> Path:
    """The robot file of a plant name (``"wam4"``) or a path to a robot file.

    Raises
    ------
    InputError
        If neither a file nor a plant with a data file goes by that name.
    """
    from cosim.fmubuild import find_plant

    path = Path(name_or_path)
    if path.suffix == ".toml" and path.is_file():
        return path.resolve()
    folder = find_plant(str(name_or_path))
    model = tomllib.loads((folder / "fmu.toml").read_text()).get("model", {})
    if "data" not in model:
        raise InputError(f"plant '{name_or_path}' has no robot file (no [model] data in its fmu.toml)")
    return (folder / model["data"]).resolve()


@cache
def robot(name_or_path: str) -> RobotModel:
    """The robot model of a plant name or robot-file path (cached).

    Raises
    ------
    InputError
        If the name does not lead to a readable robot file.
    """
    path = robot_file(name_or_path)
    try:
        return load_robot(path)
    except (OSError, ValueError) as exc:
        raise InputError(f"robot '{name_or_path}': {exc}") from exc
