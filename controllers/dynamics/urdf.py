"""A URDF arm as the project's robot file, and so as a plant FMU built from the same C sources.

``python -m controllers.tools.urdf ARM.urdf --tip LINK --name NAME --out fmus/NAME``
writes ``robot.toml`` (standard DH, which the plant sources and the
controllers read) and an ``fmu.toml`` that extends the generic arm plant (``fmus/arm``):
the serial-arm sources, this arm's numbers. ``cosim fmu build fmus/NAME``
then builds it; the folder may be written anywhere (``extends`` names the
base plant by name).

The conversion, for the chain of moving joints (revolute, continuous,
prismatic) from the URDF's root to ``tip``:

- every joint axis is placed in the root frame with all joints at zero, and
  standard DH frames are fitted to the axis lines: frame i-1's z on joint i's
  axis, x_i along the common normal of axes i and i+1, taken from the cross
  product of the axes (so it holds to round-off however close they pass;
  through frame i-1's origin when they are parallel), the last frame at the
  tip link's origin. ``theta_offset`` (and ``d`` for a prismatic joint)
  makes q = 0 the URDF's zero, and each z points along the URDF axis, so the
  joint coordinates are the URDF's (rad, or m for a prismatic joint);
- the tool frame is the tip link: its constant rotation from DH frame n is
  stored as ``[tool] rotation`` (standard DH alone fixes frame n's x along
  the last common normal, not along the tip link's);
- each DH body is a joint's child link with everything rigidly attached to
  it (fixed joints, and joints off the chain, such as a gripper's fingers,
  held at zero), its mass, COM and inertia re-expressed in its DH frame;
- the base frame is frame 0 (z along joint 1), gravity expressed in it;
- the URDF has no motors: each joint gets a geared motor (``gear`` : 1)
  whose reflected rotor inertia is ``ARMATURE_RATIO`` of the link inertia
  that joint sees at the home posture (or one ``rotor_inertia`` for all), a
  stiff transmission (joint-side stiffness ``joint_stiffness``) and the
  URDF's damping and friction, if any. These defaults are stated in the
  robot file; edit them there.

A floating or planar joint on the chain is an error naming it.
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from cosim.tomlw import inline

from .robot import dh_transform

# Consecutive axes closer to parallel than this (rad) get Hayati's beta instead of a far common normal.
NEARLY_PARALLEL = 0.1
# Lengths below this are the round-off of coordinates of metre scale (m): a common normal that short is
# one of intersecting axes. Nearly intersecting axes (1e-7 m apart) keep their distance.
ROUND_OFF = 1e-15
# Arms of the example-robot-data package (pip install example-robot-data): URDF and tip link.
EXAMPLE_ARMS = {
    "panda": ("panda_description/urdf/panda.urdf", "panda_hand_tcp"),
    "ur5": ("ur_description/urdf/ur5_robot.urdf", "tool0"),
}


def example_robot_urdf(name: str) -> tuple[Path, str]:
    """The URDF file and tip link of an arm of the example-robot-data package."""
    from importlib.metadata import PackageNotFoundError, distribution

    if name not in EXAMPLE_ARMS:
        raise ValueError(f"no example arm '{name}'; known: {sorted(EXAMPLE_ARMS)}")
    try:
        robots = Path(distribution("example-robot-data").locate_file("cmeel.prefix/share/example-robot-data/robots"))
    except PackageNotFoundError:
        raise ValueError("the example-robot-data package is not installed: pip install example-robot-data") from None
    relative, tip = EXAMPLE_ARMS[name]
    return robots / relative, tip


@dataclass
class UrdfJoint:
    name: str
    kind: str
    parent: str
    child: str
    origin: np.ndarray  # 4x4 in the parent link's frame
    axis: np.ndarray
    lower: float = -math.pi
    upper: float = math.pi
    effort: float = 100.0
    damping: float = 0.0
    friction: float = 0.0


@dataclass
class UrdfLink:
    name: str
    mass: float = 0.0
    com: np.ndarray = field(default_factory=lambda: np.zeros(3))  # in the link frame
    inertia: np.ndarray = field(default_factory=lambda: np.zeros((3, 3)))  # about the COM, link frame


def _rpy(r: float, p: float, y: float) -> np.ndarray:
    cr, sr, cp, sp, cy, sy = math.cos(r), math.sin(r), math.cos(p), math.sin(p), math.cos(y), math.sin(y)
    return np.array(
        [
            [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
            [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
            [-sp, cp * sr, cp * cr],
        ]
    )


def _origin(element) -> np.ndarray:
    T = np.eye(4)
    if element is not None:
        T[:3, 3] = [float(v) for v in element.get("xyz", "0 0 0").split()]
        T[:3, :3] = _rpy(*[float(v) for v in element.get("rpy", "0 0 0").split()])
    return T


def parse_urdf(path: Path | str) -> tuple[dict[str, UrdfLink], dict[str, UrdfJoint]]:
    """Links and joints of a URDF (inertials in each link's frame)."""
    root = ET.parse(path).getroot()
    links = {}
    for el in root.findall("link"):
        link = UrdfLink(el.get("name"))
        inertial = el.find("inertial")
        if inertial is not None:
            T = _origin(inertial.find("origin"))
            link.mass = float(inertial.find("mass").get("value"))
            i = inertial.find("inertia")
            v = {k: float(i.get(k, 0.0)) for k in ("ixx", "iyy", "izz", "ixy", "ixz", "iyz")}
            tensor = np.array(
                [[v["ixx"], v["ixy"], v["ixz"]], [v["ixy"], v["iyy"], v["iyz"]], [v["ixz"], v["iyz"], v["izz"]]]
            )
            link.com, link.inertia = T[:3, 3].copy(), T[:3, :3] @ tensor @ T[:3, :3].T
        links[link.name] = link
    joints = {}
    for el in root.findall("joint"):
        axis = el.find("axis")
        joint = UrdfJoint(
            el.get("name"),
            el.get("type"),
            el.find("parent").get("link"),
            el.find("child").get("link"),
            _origin(el.find("origin")),
            np.array([float(v) for v in (axis.get("xyz") if axis is not None else "1 0 0").split()]),
        )
        limit, dynamics = el.find("limit"), el.find("dynamics")
        if limit is not None and joint.kind in ("revolute", "prismatic"):
            joint.lower, joint.upper = float(limit.get("lower", -math.pi)), float(limit.get("upper", math.pi))
        if limit is not None:
            joint.effort = float(limit.get("effort", joint.effort))
        if dynamics is not None:
            joint.damping = float(dynamics.get("damping", 0.0))
            joint.friction = float(dynamics.get("friction", 0.0))
        joints[joint.name] = joint
    return links, joints


def _zero_pose(links: dict, joints: dict) -> tuple[str, dict[str, np.ndarray]]:
    """The root link and every link's 4x4 pose in the root frame with all joints at zero."""
    children = {j.child for j in joints.values()}
    roots = [name for name in links if name not in children]
    if len(roots) != 1:
        raise ValueError(f"the URDF must have one root link, found {roots}")
    pose = {roots[0]: np.eye(4)}
    pending = list(joints.values())
    while pending:
        ready = [j for j in pending if j.parent in pose]
        if not ready:
            raise ValueError(f"joints {[j.name for j in pending]} hang from links outside the tree")
        for j in ready:
            pose[j.child] = pose[j.parent] @ j.origin
            pending.remove(j)
    return roots[0], pose


def _chain(joints: dict, root: str, tip: str, links: dict) -> list[UrdfJoint]:
    if tip not in links:
        from cosim.errors import closest

        raise ValueError(f"no link '{tip}' in the URDF" + closest(tip, list(links)))
    by_child = {j.child: j for j in joints.values()}
    path, link = [], tip
    while link != root:
        joint = by_child[link]
        path.append(joint)
        link = joint.parent
    return path[::-1]


def _lumped(body_links: list[str], links: dict, pose: dict) -> tuple[float, np.ndarray, np.ndarray]:
    """Mass, COM and inertia about the COM (root frame, zero pose) of rigidly joined links."""
    mass = sum(links[n].mass for n in body_links)
    if mass <= 0.0:
        return 0.0, np.zeros(3), np.zeros((3, 3))
    coms = {n: pose[n][:3, :3] @ links[n].com + pose[n][:3, 3] for n in body_links}
    com = sum(links[n].mass * coms[n] for n in body_links) / mass
    inertia = np.zeros((3, 3))
    for n in body_links:
        R, r = pose[n][:3, :3], coms[n] - com
        inertia += R @ links[n].inertia @ R.T + links[n].mass * (r @ r * np.eye(3) - np.outer(r, r))
    return mass, com, inertia


def _bodies(chain: list[UrdfJoint], joints: dict, links: dict) -> list[list[str]]:
    """The links each chain joint moves, up to the next chain joint."""
    moving = {j.name for j in chain}
    children: dict[str, list[UrdfJoint]] = {}
    for j in joints.values():
        children.setdefault(j.parent, []).append(j)
    bodies = []
    for joint in chain:
        members, stack = [], [joint.child]
        while stack:
            name = stack.pop()
            members.append(name)
            stack += [j.child for j in children.get(name, []) if j.name not in moving]
        bodies.append(members)
    return bodies


def _common_normal(o: np.ndarray, u: np.ndarray, p: np.ndarray, v: np.ndarray) -> tuple[float, np.ndarray, float]:
    """The common normal of the lines ``o + s u`` and ``p + t v`` (unit directions, not parallel).

    Its direction is the cross product ``n = u x v`` (no difference of nearly equal points, so it holds
    to round-off however close the lines pass); its length is the distance along it, ``(p - o) . n``;
    its foot on the first line is at ``s = ((p - o) x v) . n / |n|^2``.

    Returns
    -------
    s, x, a
        The foot's parameter on the first line, the unit normal (pointing from the first line to the
        second, or along ``n`` when they intersect) and the distance between the lines (>= 0).
    """
    n = np.cross(u, v)
    nn = n @ n
    x = n / math.sqrt(nn)
    w = p - o
    a = float(w @ x)
    if abs(a) < ROUND_OFF:  # they intersect
        a = 0.0
    elif a < 0.0:
        x, a = -x, -a
    return float(np.cross(w, v) @ n / nn), x, a


def _dh_frames(points: list[np.ndarray], axes: list[np.ndarray], tip: np.ndarray, base_x: np.ndarray):
    """DH frames fitted to joint axis lines: (R, o) of frames 0..n, and (alpha, a, d, theta0, beta) per joint.

    Axes at an angle above ``NEARLY_PARALLEL`` (rad) get standard DH, x along their common normal.
    Closer to parallel, the common normal runs far away (r / angle: 1e5 m for axes 4e-6 apart) and
    the fit would lose its precision in the cancelling offsets, so the frame takes Hayati's form:
    x along the normal through the previous origin, then ``Ry(beta)`` (zero for parallel axes).
    """
    n = len(axes)
    z0 = axes[0]
    o0 = points[0] - (points[0] @ z0) * z0  # the point of axis 1 nearest the root origin
    # x0: the root's x made normal to z0, as (z0 x base_x) x z0 (products, not the difference
    # base_x - (base_x . z0) z0, which cancels when z0 is near base_x and leaves x0 off normal)
    x0 = np.cross(np.cross(z0, base_x), z0)
    if np.linalg.norm(x0) < 1e-6:
        x0 = np.cross(np.cross(z0, np.array([0.0, 1.0, 0.0])), z0)
    x0 /= np.linalg.norm(x0)
    frames = [(np.column_stack([x0, np.cross(z0, x0), z0]), o0)]
    params = []
    for i in range(n):
        R_prev, o_prev = frames[-1]
        x_prev, z_prev = R_prev[:, 0], R_prev[:, 2]
        hayati = False
        if i + 1 < n:
            z, p = axes[i + 1], points[i + 1]
            if np.linalg.norm(np.cross(z_prev, z)) > NEARLY_PARALLEL:  # skew or intersecting
                s, x, a = _common_normal(o_prev, z_prev, p, z)
            else:  # (nearly) parallel: the normal through o_(i-1), to where axis i+1 crosses its plane
                hayati = True
                s = 0.0
                w = p - o_prev
                radial = w - ((w @ z_prev) / (z @ z_prev)) * z
                a = float(np.linalg.norm(radial))
                x, a = (radial / a, a) if a > ROUND_OFF else (x_prev, 0.0)
        else:  # the last frame: at the tip link's origin, z along axis n
            z = z_prev
            s = float((tip - o_prev) @ z_prev)
            radial = tip - o_prev - s * z_prev
            a = float(np.linalg.norm(radial))
            x, a = (radial / a, a) if a > ROUND_OFF else (x_prev, 0.0)
        x = x - (x @ z_prev) * z_prev  # exactly normal to z_(i-1), to round-off
        x /= np.linalg.norm(x)
        y = np.cross(z_prev, x)
        # z in the frame (x, y, z_(i-1)) is (sin b, -sin a cos b, cos a cos b) after Rx(a) Ry(b)
        zx, zy, zz = z @ x, z @ y, z @ z_prev
        beta = math.atan2(zx, math.hypot(zy, zz)) if hayati else 0.0
        alpha = math.atan2(-zy, zz) + 0.0  # + 0.0: no -0.0 in the robot file
        theta0 = math.atan2(np.cross(x_prev, x) @ z_prev, x_prev @ x)
        origin = o_prev + s * z_prev + a * x
        if hayati:  # frame i's x is the normal turned by Ry(beta)
            x = np.column_stack([x, y, z_prev]) @ dh_transform(alpha, 0.0, 0.0, 0.0, beta)[0][:, 0]
            x = (x - (x @ z) * z) / np.linalg.norm(x - (x @ z) * z)
        frames.append((np.column_stack([x, np.cross(z, x), z]), origin))
        params.append((alpha, a, s, theta0, beta))
    return frames, params


# Converter defaults for what a URDF does not give (the motors and transmission), stated in every robot
# file it writes. The armature: each joint's reflected rotor inertia gear^2 Jm is ARMATURE_RATIO of
# the links' inertia that joint sees at the home posture (H_ii, without rotors): the WAM's shoulder
# joints have 0.29 and 0.30. One fixed rotor for every joint would dominate a small arm's wrist.
# A floor of ARMATURE_FLOOR of the largest keeps every rotor's inertia positive.
ARMATURE_RATIO = 0.3
ARMATURE_FLOOR = 1e-3


def robot_tables(
    urdf: Path | str,
    tip: str,
    name: str,
    gear: float = 100.0,
    rotor_inertia: float | None = None,
    joint_stiffness: float = 3e4,
    gravity=(0.0, 0.0, -9.81),
    armature_ratio: float = ARMATURE_RATIO,
) -> dict:
    """The robot file's tables (for ``tomllib``-style dumping) of the URDF chain from its root to ``tip``.

    Parameters
    ----------
    gear
        Motor gear ratio per joint (rad of motor per rad, or per m of a prismatic joint).
    rotor_inertia
        One rotor inertia for every motor (kg m^2); by default each is scaled to the arm
        (``armature_ratio`` of the link inertia its joint sees at the home posture, over gear^2).
    joint_stiffness
        Transmission stiffness, joint side (N m/rad or N/m).
    """
    links, joints = parse_urdf(urdf)
    root, pose = _zero_pose(links, joints)
    chain = _chain(joints, root, tip, links)
    for j in chain:
        if j.kind not in ("revolute", "continuous", "prismatic", "fixed"):
            raise ValueError(
                f"joint '{j.name}' on the chain is {j.kind}: only revolute, continuous and prismatic joints move"
            )
    moving = [j for j in chain if j.kind != "fixed"]
    if not moving:
        raise ValueError(f"no moving joint between '{root}' and '{tip}'")
    points, axes = [], []
    for j in moving:
        T = pose[j.parent] @ j.origin
        axis = T[:3, :3] @ (j.axis / np.linalg.norm(j.axis))
        points.append(T[:3, 3])
        axes.append(axis / np.linalg.norm(axis))
    frames, params = _dh_frames(points, axes, pose[tip][:3, 3], np.array([1.0, 0.0, 0.0]))
    bodies = _bodies(moving, joints, links)
    n = len(moving)
    joint_tables = [
        _joint_table(j, dh, body, frames[i + 1], links, pose)
        for i, (j, dh, body) in enumerate(zip(moving, params, bodies, strict=True))
    ]
    R0 = frames[0][0]
    Rn, on = frames[n]
    motor_stiffness = joint_stiffness / gear**2
    tables = {
        "robot": {
            "name": name,
            "description": f"{name} from {Path(urdf).name} (root '{root}' to '{tip}'), "
            "standard DH fitted by controllers.dynamics.urdf",
            "dof": n,
            "gravity": [float(x) for x in R0.T @ np.asarray(gravity, dtype=float)],
            "source_urdf": str(Path(urdf).name),
            "tip_link": tip,
            "base_rotation": [float(x) for x in R0.ravel()],
            "base_origin": [float(x) for x in frames[0][1]],
        },
        "joint": joint_tables,
        # The tip link in DH frame n: standard DH fixes frame n's x along the last common normal, so the
        # tip link's own orientation is a constant rotation away (and its origin is frame n's).
        "tool": {
            "alpha": 0.0,
            "a": 0.0,
            "d": 0.0,
            "theta_offset": 0.0,
            "rotation": [float(x) for x in (Rn.T @ pose[tip][:3, :3]).ravel()],
            "origin": [float(x) for x in Rn.T @ (pose[tip][:3, 3] - on)],
        },
        "postures": {"home": [0.5 * (t["q_min"] + t["q_max"]) for t in joint_tables]},  # mid-range
        "transmission": {
            "j2mp": (np.eye(n) * gear).tolist(),
            "cable_stiffness": [motor_stiffness] * n,
            "cable_damping": [1e-4] * n,
        },
        "motor": {
            "rotor_inertia": [0.0] * n,
            "torque_limit": [max(j.effort, 1e-3) / gear for j in moving],
            "viscous": [1e-4] * n,
            "current_loop_bandwidth": 2 * math.pi * 1000.0,
            "ripple": 0.0,
            "ripple_periods": 8.0,
        },
        "friction": {
            "viscous": [j.damping for j in moving],
            "coulomb_positive": [j.friction for j in moving],
            "coulomb_negative": [j.friction for j in moving],
            "velocity": 0.01,
        },
        "sensor": {"resolver_counts": 65536},
        "simulation": {"internal_step": 5e-5},
    }
    tables["motor"]["rotor_inertia"] = (
        [rotor_inertia] * n if rotor_inertia is not None else _scaled_rotors(tables, gear, armature_ratio)
    )
    return tables


def _joint_table(j: UrdfJoint, dh: tuple, body: list[str], frame: tuple, links: dict, pose: dict) -> dict:
    """One ``[[joint]]`` table: the DH numbers, limits and the lumped body in its DH frame."""
    alpha, a, d, theta0, beta = dh
    R, o = frame
    mass, com, inertia = _lumped(body, links, pose)
    c, I_ = R.T @ (com - o), R.T @ inertia @ R
    # Round-off of the frame change (1e-18 m where the URDF has 0) is written as 0, so a robot file
    # does not depend on the machine's last bits.
    c[np.abs(c) < ROUND_OFF] = 0.0
    I_[np.abs(I_) < ROUND_OFF * np.max(np.abs(I_), initial=0.0)] = 0.0
    limited = j.kind in ("revolute", "prismatic")
    table = {
        "name": j.name,
        "alpha": alpha,
        "a": a,
        "d": d,
        "theta_offset": theta0,
        "q_min": j.lower if limited else -math.pi,
        "q_max": j.upper if limited else math.pi,
        "mass": mass,
        "com": [float(x) for x in c],
        "inertia": [float(I_[i, j]) for i, j in ((0, 0), (1, 1), (2, 2), (0, 1), (0, 2), (1, 2))],
    }
    if j.kind == "prismatic":
        table["prismatic"] = True
    if beta != 0.0:
        table["beta"] = beta
    return table


def _scaled_rotors(tables: dict, gear: float, ratio: float) -> list[float]:
    """Rotor inertias whose reflected inertia is ``ratio`` of each joint's link inertia at home."""
    from .closed_forms import mass_matrix
    from .robot import robot_from_tables
    from .tree import from_robot

    tree = from_robot(robot_from_tables(tables))  # rotor inertias still zero
    seen = np.diag(mass_matrix(tree, np.array(tables["postures"]["home"])))
    armature = ratio * np.maximum(seen, ARMATURE_FLOOR * seen.max())
    return [float(x) for x in armature / gear**2]


def write_robot_file(tables: dict, path: Path, header: str = "") -> None:
    """``robot.toml`` from :func:`robot_tables`."""
    lines = [f"# {line}".rstrip() for line in header.splitlines()] + [""]
    for key, table in tables.items():
        if key == "joint":
            continue
        lines.append(f"[{key}]")
        lines += [f"{k} = {inline(v)}" for k, v in table.items()]
        lines.append("")
        if key == "robot":
            for joint in tables["joint"]:
                lines.append("[[joint]]")
                lines += [f"{k} = {inline(v)}" for k, v in joint.items()]
                lines.append("")
    path.write_text("\n".join(lines))


FMU_TOML = """# {name}: the generic serial-arm plant (fmus/arm: its C sources and variables)
# with this folder's robot file, generated from {urdf} by controllers.tools.urdf.

[model]
extends = "arm"
identifier = "{name}"
description = "{name} arm from {urdf}, built from the serial-arm sources of fmus/arm"
data = "robot.toml"
"""


def write_plant(tables: dict, out: Path | str, name: str, urdf_name: str) -> Path:
    """Write a plant folder (``robot.toml`` and an ``fmu.toml`` extending the arm plant) anywhere.

    The ``fmu.toml`` names its base by plant name (``extends = "arm"``), so
    the folder builds wherever it is written (``cosim fmu build OUT``).
    """
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    write_robot_file(
        tables,
        out / "robot.toml",
        f"{name}: generated by python -m controllers.tools.urdf from {urdf_name}.\n"
        "Kinematics and inertias from the URDF; the motor, transmission and friction\n"
        "data are the converter's defaults (the URDF has none): edit them here.",
    )
    (out / "fmu.toml").write_text(FMU_TOML.format(name=name, urdf=urdf_name))
    return out
