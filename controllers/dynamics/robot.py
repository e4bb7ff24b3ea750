"""The nominal robot model, read from the same robot file as the plant FMU.

:func:`load_robot` turns a robot file (``fmus/<arm>/robot.toml``) into a
frozen :class:`RobotModel`: standard DH kinematics, link inertial data (the
true parameters, for tests and audits only: controllers get none unless a
study asks), gravity, rotor inertias and the joint-motor transmission maps.

``python -m controllers.tools.robot ROBOT_FILE --modes`` prints the first
transmission mode of each joint (``arm_dynamics.transmission_modes``), the
figures the robot file's chosen cable stiffnesses are argued from.
"""

from __future__ import annotations

import tomllib
from collections.abc import Mapping
from dataclasses import dataclass, field, replace
from pathlib import Path
from types import MappingProxyType

import numpy as np


@dataclass(frozen=True)
class Link:
    """One DH link: its joint's geometry and the link's inertial data.

    Attributes
    ----------
    alpha, a, d, theta_offset
        Standard DH parameters; frame i from frame i-1 is
        ``Rz(q + theta_offset) Tz(d) Tx(a) Rx(alpha)``.
    mass
        kg.
    com
        Centre of mass in frame i (m).
    inertia
        3x3 inertia tensor about the COM, in frame i (kg m^2).
    """

    name: str
    alpha: float
    a: float
    d: float
    theta_offset: float
    mass: float
    com: np.ndarray
    inertia: np.ndarray
    q_min: float = -np.inf
    q_max: float = np.inf


def inertia_matrix(six: list[float] | np.ndarray) -> np.ndarray:
    """The symmetric tensor from ``[Ixx, Iyy, Izz, Ixy, Ixz, Iyz]``."""
    xx, yy, zz, xy, xz, yz = six
    return np.array([[xx, xy, xz], [xy, yy, yz], [xz, yz, zz]], dtype=float)


def dh_transform(alpha: float, a: float, d: float, theta: float) -> tuple[np.ndarray, np.ndarray]:
    """Rotation and origin of frame i in frame i-1 (standard DH)."""
    ct, st, ca, sa = np.cos(theta), np.sin(theta), np.cos(alpha), np.sin(alpha)
    R = np.array([[ct, -st * ca, st * sa], [st, ct * ca, -ct * sa], [0.0, sa, ca]])
    return R, np.array([a * ct, a * st, d])


@dataclass(frozen=True)
class RobotModel:
    """A serial arm with revolute joints, its rotors and its transmission."""

    name: str
    links: tuple[Link, ...]
    tool: tuple[float, float, float, float]
    gravity: np.ndarray
    j2mp: np.ndarray
    rotor_inertia: np.ndarray
    data: Mapping = field(repr=False, compare=False, default_factory=dict)
    path: Path | None = None

    @property
    def dof(self) -> int:
        """Number of joints."""
        return len(self.links)

    @property
    def j2mt(self) -> np.ndarray:
        """Motor torques from joint torques: ``tau_m = j2mt @ tau`` (``inv(j2mp).T``)."""
        return np.linalg.inv(self.j2mp).T

    def joint_to_motor_angles(self, q: np.ndarray) -> np.ndarray:
        """``theta_m = j2mp q``."""
        return self.j2mp @ q

    def motor_to_joint_angles(self, theta_m: np.ndarray) -> np.ndarray:
        """``q = inv(j2mp) theta_m``."""
        return np.linalg.solve(self.j2mp, theta_m)

    def reflected_rotor_inertia(self) -> np.ndarray:
        """Rotor inertia seen at the joints: ``j2mp^T diag(Jm) j2mp``."""
        return self.j2mp.T @ np.diag(self.rotor_inertia) @ self.j2mp

    def frames(self, q: np.ndarray) -> list[tuple[np.ndarray, np.ndarray]]:
        """World rotation and origin of frames 1..n and the tool frame."""
        R, p = np.eye(3), np.zeros(3)
        out = []
        for link, qi in zip(self.links, q, strict=True):
            Ri, pi = dh_transform(link.alpha, link.a, link.d, qi + link.theta_offset)
            R, p = R @ Ri, p + R @ pi
            out.append((R, p))
        Rt, pt = dh_transform(self.tool[0], self.tool[1], self.tool[2], self.tool[3])
        out.append((R @ Rt, p + R @ pt))
        return out

    def tip_position(self, q: np.ndarray) -> np.ndarray:
        """Origin of the tool frame in the world (m)."""
        return self.frames(q)[-1][1]

    def with_payload(self, mass: float, com=(0.0, 0.0, 0.0), inertia=(0.0,) * 6) -> RobotModel:
        """The same arm with a rigid payload on the last link.

        Parameters
        ----------
        mass
            kg.
        com
            Payload COM in the tool frame (m).
        inertia
            ``[Ixx, Iyy, Izz, Ixy, Ixz, Iyz]`` about the payload COM, tool frame.
        """
        if mass == 0.0:
            return self
        last = self.links[-1]
        Rt, pt = dh_transform(*self.tool[:3], self.tool[3])
        c_p = pt + Rt @ np.asarray(com, dtype=float)  # payload COM in frame n
        I_p = Rt @ inertia_matrix(inertia) @ Rt.T
        m = last.mass + mass
        c = (last.mass * last.com + mass * c_p) / m

        # Parallel-axis theorem: both tensors moved to the combined COM.
        def about_c(tensor, mi, ci):
            r = ci - c
            return tensor + mi * (r @ r * np.eye(3) - np.outer(r, r))

        tensor = about_c(last.inertia, last.mass, last.com) + about_c(I_p, mass, c_p)
        return replace(self, links=self.links[:-1] + (replace(last, mass=m, com=c, inertia=tensor),))


def load_robot(path: Path | str) -> RobotModel:
    """Read a robot file.

    Raises
    ------
    ValueError
        If a required table or key is missing or a size disagrees with ``dof``.
    """
    path = Path(path)
    data = tomllib.loads(path.read_text())
    try:
        robot, joints, tool = data["robot"], data["joint"], data["tool"]
        n = robot["dof"]
        links = tuple(
            Link(
                j["name"],
                j["alpha"],
                j["a"],
                j["d"],
                j["theta_offset"],
                j["mass"],
                np.array(j["com"], dtype=float),
                inertia_matrix(j["inertia"]),
                j.get("q_min", -np.inf),
                j.get("q_max", np.inf),
            )
            for j in joints
        )
        j2mp = np.array(data["transmission"]["j2mp"], dtype=float)
        rotor = np.array(data["motor"]["rotor_inertia"], dtype=float)
        tool_dh = (tool["alpha"], tool["a"], tool["d"], tool["theta_offset"])
        gravity = np.array(robot["gravity"], dtype=float)
    except KeyError as exc:
        raise ValueError(f"{path}: missing key {exc}") from None
    if len(links) != n or j2mp.shape != (n, n) or rotor.shape != (n,):
        raise ValueError(f"{path}: robot.dof = {n} but the joints, j2mp or rotor_inertia disagree")
    return RobotModel(robot["name"], links, tool_dh, gravity, j2mp, rotor, data, path)


def read_only(model: RobotModel) -> RobotModel:
    """``model`` with every array (its own and its links') and its robot-file tables made read-only,
    for sharing.

    Returns
    -------
    RobotModel
        The same object: the arrays' ``writeable`` flags are cleared in place,
        and ``data`` (the robot file's tables) becomes mapping proxies and
        tuples.
    """
    arrays = [model.gravity, model.j2mp, model.rotor_inertia]
    for link in model.links:
        arrays += [value for value in vars(link).values() if isinstance(value, np.ndarray)]
    for array in arrays:
        array.flags.writeable = False
    object.__setattr__(model, "data", _frozen_tables(model.data))
    return model


def _frozen_tables(value):
    """A robot file's tables that refuse changes: dicts as mapping proxies, lists as tuples."""
    if isinstance(value, dict):
        return MappingProxyType({k: _frozen_tables(v) for k, v in value.items()})
    if isinstance(value, list):
        return tuple(_frozen_tables(v) for v in value)
    return value
