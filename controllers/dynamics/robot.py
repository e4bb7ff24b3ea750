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
        ``Rz(q + theta_offset) Tz(d) Tx(a) Rx(alpha) Ry(beta)``, or for a
        prismatic joint ``Rz(theta_offset) Tz(d + q) Tx(a) Rx(alpha) Ry(beta)``
        (q in m).
    beta
        Hayati's rotation about y, zero unless axes i and i+1 are nearly but
        not exactly parallel: standard DH would put their common normal far
        away (r / angle) and lose precision in the cancelling offsets.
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
    prismatic: bool = False
    beta: float = 0.0

    def transform(self, q: float) -> tuple[np.ndarray, np.ndarray]:
        """Rotation and origin of frame i in frame i-1 at joint coordinate q: an angle added to
        ``theta_offset``, or for a prismatic joint a length added to ``d``."""
        if self.prismatic:
            return dh_transform(self.alpha, self.a, self.d + q, self.theta_offset, self.beta)
        return dh_transform(self.alpha, self.a, self.d, q + self.theta_offset, self.beta)


def inertia_matrix(six: list[float] | np.ndarray) -> np.ndarray:
    """The symmetric tensor from ``[Ixx, Iyy, Izz, Ixy, Ixz, Iyz]``."""
    xx, yy, zz, xy, xz, yz = six
    return np.array([[xx, xy, xz], [xy, yy, yz], [xz, yz, zz]], dtype=float)


def dh_transform(alpha: float, a: float, d: float, theta: float, beta: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """Rotation and origin of frame i in frame i-1: standard DH ``Rz(theta) Tz(d) Tx(a) Rx(alpha)``,
    then Hayati's ``Ry(beta)`` (zero but for nearly parallel axes)."""
    ct, st, ca, sa = np.cos(theta), np.sin(theta), np.cos(alpha), np.sin(alpha)
    R = np.array([[ct, -st * ca, st * sa], [st, ct * ca, -ct * sa], [0.0, sa, ca]])
    if beta != 0.0:
        cb, sb = np.cos(beta), np.sin(beta)
        R = R @ np.array([[cb, 0.0, sb], [0.0, 1.0, 0.0], [-sb, 0.0, cb]])
    return R, np.array([a * ct, a * st, d])


@dataclass(frozen=True)
class RobotModel:
    """A serial arm with revolute and prismatic joints, its rotors and its transmission.

    The tool frame is the DH part ``tool`` (alpha, a, d, theta_offset) after frame n, then the constant
    ``tool_rotation``, ``tool_origin`` in the frame it reaches (a URDF arm's tip link, which standard DH
    alone cannot reach: its rotation about the last axis and its tilt are free).
    """

    name: str
    links: tuple[Link, ...]
    tool: tuple[float, float, float, float]
    gravity: np.ndarray
    j2mp: np.ndarray
    rotor_inertia: np.ndarray
    data: Mapping = field(repr=False, compare=False, default_factory=dict)
    path: Path | None = None
    tool_rotation: np.ndarray = field(default_factory=lambda: np.eye(3))
    tool_origin: np.ndarray = field(default_factory=lambda: np.zeros(3))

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

    @property
    def prismatic(self) -> np.ndarray:
        """Per joint, whether it is prismatic."""
        return np.array([link.prismatic for link in self.links], dtype=bool)

    def tool_frame(self) -> tuple[np.ndarray, np.ndarray]:
        """Rotation and origin of the tool frame in frame n."""
        Rt, pt = dh_transform(*self.tool)
        return Rt @ self.tool_rotation, pt + Rt @ self.tool_origin

    def frames(self, q: np.ndarray) -> list[tuple[np.ndarray, np.ndarray]]:
        """World rotation and origin of frames 1..n and the tool frame."""
        R, p = np.eye(3), np.zeros(3)
        out = []
        for link, qi in zip(self.links, q, strict=True):
            Ri, pi = link.transform(qi)
            R, p = R @ Ri, p + R @ pi
            out.append((R, p))
        Rt, pt = self.tool_frame()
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
        Rt, pt = self.tool_frame()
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
        If a required table or key is missing, a size disagrees with ``dof``, a joint's
        ``prismatic`` is not true or false, or ``tool.rotation`` is not a rotation.
    """
    path = Path(path)
    return robot_from_tables(tomllib.loads(path.read_text()), path)


def robot_from_tables(data: dict, path: Path | None = None) -> RobotModel:
    """A robot file's model from its tables (as ``tomllib`` reads them); ``path``, if any, names it."""
    where = path if path is not None else "robot tables"
    try:
        robot, joints, tool = data["robot"], data["joint"], data["tool"]
        n = robot["dof"]
        links = tuple(_link(j, i, where) for i, j in enumerate(joints))
        j2mp = np.array(data["transmission"]["j2mp"], dtype=float)
        rotor = np.array(data["motor"]["rotor_inertia"], dtype=float)
        tool_dh = (tool["alpha"], tool["a"], tool["d"], tool["theta_offset"])
        gravity = np.array(robot["gravity"], dtype=float)
    except KeyError as exc:
        raise ValueError(f"{where}: missing key {exc}") from None
    if len(links) != n or j2mp.shape != (n, n) or rotor.shape != (n,):
        raise ValueError(f"{where}: robot.dof = {n} but the joints, j2mp or rotor_inertia disagree")
    rotation, origin = _tool_offset(tool, where)
    return RobotModel(robot["name"], links, tool_dh, gravity, j2mp, rotor, data, path, rotation, origin)


def _link(j: dict, i: int, path: Path | str) -> Link:
    prismatic = j.get("prismatic", False)
    if not isinstance(prismatic, bool):
        raise ValueError(f"{path}: joint[{i}].prismatic must be true or false, got {prismatic!r}")
    return Link(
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
        prismatic,
        float(j.get("beta", 0.0)),
    )


def _tool_offset(tool: dict, path: Path | str) -> tuple[np.ndarray, np.ndarray]:
    """``tool.rotation`` (row-major, 9 numbers) and ``tool.origin`` (3), identity and zero by default."""
    rotation = np.array(tool.get("rotation", np.eye(3).ravel()), dtype=float)
    origin = np.array(tool.get("origin", np.zeros(3)), dtype=float)
    if rotation.shape != (9,) or origin.shape != (3,):
        raise ValueError(f"{path}: tool.rotation must have 9 numbers (row-major) and tool.origin 3")
    rotation = rotation.reshape(3, 3)
    if np.max(np.abs(rotation @ rotation.T - np.eye(3))) > 1e-9 or np.linalg.det(rotation) < 0.0:
        raise ValueError(f"{path}: tool.rotation is not a rotation (orthonormal, determinant +1)")
    return rotation, origin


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
    arrays = [model.gravity, model.j2mp, model.rotor_inertia, model.tool_rotation, model.tool_origin]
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
