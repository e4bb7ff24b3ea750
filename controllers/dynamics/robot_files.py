"""Finding a robot file by plant name or path, and its shared read-only model, for blocks configured from a study."""

from __future__ import annotations

from functools import lru_cache
from pathlib import Path

from cosim.errors import InputError

from .robot import RobotModel, load_robot, read_only


def robot_file(name_or_path: str | Path) -> Path:
    """The robot file of a plant name (``"wam4"``) or a path to a robot file.

    Raises
    ------
    InputError
        If neither a file nor a plant with a data file goes by that name.
    """
    from cosim.fmubuild import plant_data_file

    path = Path(name_or_path)
    if path.suffix == ".toml" and path.is_file():
        return path.resolve()
    return plant_data_file(str(name_or_path))


def find_robot(name_or_path: str | Path) -> RobotModel:
    """The robot model of a plant name or robot-file path, read-only and shared.

    Models are cached by resolved file and its modification time, so an
    edited robot file is read again in the same process, and two names for
    one file share one model. Its arrays are read-only: a block that wants
    other numbers makes its own copy instead of changing everyone's.

    Raises
    ------
    InputError
        If the name does not lead to a readable robot file.
    """
    path = robot_file(name_or_path)
    stat = path.stat()
    try:
        return _load(path, stat.st_mtime_ns, stat.st_size)
    except (OSError, ValueError) as exc:
        raise InputError(f"robot '{name_or_path}': {exc}") from exc


@lru_cache(maxsize=64)
def _load(path: Path, mtime_ns: int, size: int) -> RobotModel:
    """One robot file's model at one version of the file (the key's mtime and size)."""
    return read_only(load_robot(path))
