"""The joint P.D. loop linearised: the sampled-data model that python-control analyses.

The plant is the arm FMU's (``fmus/arm/sources``) linearised at rest at a
posture: the links' mass matrix ``M(q)`` (payload included), gravity's
stiffness ``dG/dq``, joint viscous friction, the cables (stiffness and
damping at each motor shaft, through ``j2mp`` and the 2-3 differential),
the rotors with their viscous friction, and the first-order current loop.
Left out, because they have no linearisation at rest or none that matters:
Coulomb friction (its tanh slope at zero velocity is a huge damping the
moving arm never sees; leaving it out errs on the unstable side), the 5 %
torque ripple and the resolver quantization (a noise, not a dynamic).

The controller is the one the studies run on the master: every tick ``h``
(4 kHz) the resolvers are read and the velocity is the first-order low pass
of the backward difference (:class:`controllers.blocks.sensing.JointSensing`);
every ``pd_period`` ticks (2 kHz) the P.D. of eq. 6 with ``a_hat = 0``,
``tau = -K_D (qd~ + Lambda q~)``, is computed from that tick's sample, turned
into motor torques by ``inv(j2mp)^T`` and held (zero-order hold), after
``delay`` ticks of I/O delay (0 on this project's master: a block's output
reaches the FMU before it steps).

Lifted over one P.D. period, the loop is an exact discrete-time LTI system
(the plant is discretised with its zero-order hold by the matrix exponential,
the filter is already discrete), returned as python-control ``StateSpace``
objects in a :class:`LiftedLoop` (:func:`lifted_loop`): the loop broken at
the commanded joint torques, the loop broken at one joint with the others
closed (whose gain margin is the factor by which that joint's ``K_D``, and
with it ``K_D Lambda``, can grow), and the closed loop's step response.
:func:`stability_bound` bisects the closed loop's spectral radius for that
factor directly, over several postures.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import control
import numpy as np
from scipy.linalg import expm

from ..dynamics.closed_forms import gravity_vector, mass_matrix
from ..dynamics.robot import RobotModel
from ..dynamics.tree import from_robot


@dataclass(frozen=True)
class PlantSettings:
    """The plant's numbers that the loop depends on; defaults from the robot file.

    Attributes
    ----------
    payload_mass
        Point payload at the toolplate (kg), as the FMU's ``payload_mass``.
    cable_stiffness, cable_damping, motor_viscous, joint_viscous
        Per joint, motor-side for the cables (N.m/rad, N.m.s/rad); None: the robot file's.
    current_loop_bandwidth
        rad/s; 0 is an ideal current loop. None: the robot file's.
    """

    payload_mass: float = 0.0
    cable_stiffness: np.ndarray | None = None
    cable_damping: np.ndarray | None = None
    motor_viscous: np.ndarray | None = None
    joint_viscous: np.ndarray | None = None
    current_loop_bandwidth: float | None = None


@dataclass(frozen=True)
class ControllerSettings:
    """The P.D. as the master runs it.

    Attributes
    ----------
    kd, lambda_
        Diagonals of K_D (N.m.s/rad) and Lambda (1/s): ``Kp = K_D Lambda``.
    bandwidth
        Corner of the velocity filter (rad/s).
    tick
        The master's step h (s): the resolver and filter rate.
    pd_period
        Ticks per P.D. computation (and zero-order hold).
    delay
        Ticks from a sample to the torque computed from it reaching the motors (``< pd_period``
        or equal to it).
    scale
        Per-joint factor on both gains (what the gain search varies); None: 1.
    """

    kd: np.ndarray
    lambda_: np.ndarray
    bandwidth: float = 1000.0
    tick: float = 2.5e-4
    pd_period: int = 2
    delay: int = 0
    scale: np.ndarray | None = None

    def gains(self) -> tuple[np.ndarray, np.ndarray]:
        """``(K_D, K_D Lambda)`` with the per-joint scale applied."""
        kd = np.asarray(self.kd, float) * (1.0 if self.scale is None else np.asarray(self.scale, float))
        return kd, kd * np.asarray(self.lambda_, float)


def _robot_vector(robot: RobotModel, table: str, key: str, value) -> np.ndarray:
    """``value`` per joint, or the robot file's ``[table] key`` when it is None."""
    if value is not None:
        return np.broadcast_to(np.asarray(value, float), (robot.dof,)).copy()
    return np.asarray(robot.data[table][key], float)


def plant_matrices(robot: RobotModel, q: np.ndarray, plant: PlantSettings = PlantSettings()):
    """Continuous ``(A, B, C)`` of the arm at rest at ``q``.

    State ``[q, theta_m, qd, omega_m, tau_m]`` (``5 n``), input the joint
    torques the controller commands (mapped to motor torque commands by
    ``inv(j2mp)^T``), output the joint angles the resolvers give
    (``inv(j2mp) theta_m``). With an ideal current loop the ``tau_m`` states
    follow the command instantly and are dropped (``4 n`` states).
    """
    n = robot.dof
    arm = robot.with_payload(plant.payload_mass)
    tree = from_robot(arm)
    M = mass_matrix(tree, q)
    gravity_stiffness = np.zeros((n, n))
    step = 1e-6
    for j in range(n):
        dq = np.zeros(n)
        dq[j] = step
        gravity_stiffness[:, j] = (gravity_vector(tree, q + dq) - gravity_vector(tree, q - dq)) / (2 * step)
    N = robot.j2mp
    K = np.diag(_robot_vector(robot, "transmission", "cable_stiffness", plant.cable_stiffness))
    Cc = np.diag(_robot_vector(robot, "transmission", "cable_damping", plant.cable_damping))
    Bm = np.diag(_robot_vector(robot, "motor", "viscous", plant.motor_viscous))
    friction = robot.data.get("friction", {})
    Dl = np.diag(
        _robot_vector(robot, "friction", "viscous", plant.joint_viscous)
        if plant.joint_viscous is not None or "viscous" in friction
        else np.zeros(n)
    )
    Jm_inv = np.diag(1.0 / robot.rotor_inertia)
    M_inv = np.linalg.inv(M)
    bandwidth = (
        plant.current_loop_bandwidth
        if plant.current_loop_bandwidth is not None
        else float(robot.data["motor"].get("current_loop_bandwidth", 0.0))
    )
    j2mt = np.linalg.inv(N).T
    eye, Z = np.eye(n), np.zeros((n, n))
    # Link side: M qdd = N^T [K (th - N q) + C (om - N qd)] - D qd - dG/dq q
    link = np.hstack(
        [M_inv @ (-N.T @ K @ N - gravity_stiffness), M_inv @ N.T @ K, M_inv @ (-N.T @ Cc @ N - Dl), M_inv @ N.T @ Cc]
    )
    # Motor side: Jm om' = tau_m - K (th - N q) - C (om - N qd) - Bm om
    motor = np.hstack([Jm_inv @ K @ N, -Jm_inv @ K, Jm_inv @ Cc @ N, -Jm_inv @ (Cc + Bm)])
    mechanics = np.vstack([np.hstack([Z, Z, eye, Z]), np.hstack([Z, Z, Z, eye]), link, motor])
    if bandwidth > 0:
        A = np.zeros((5 * n, 5 * n))
        A[: 4 * n, : 4 * n] = mechanics
        A[3 * n : 4 * n, 4 * n :] = Jm_inv
        A[4 * n :, 4 * n :] = -bandwidth * eye
        B = np.zeros((5 * n, n))
        B[4 * n :] = bandwidth * j2mt
    else:
        A = mechanics
        B = np.zeros((4 * n, n))
        B[3 * n : 4 * n] = Jm_inv @ j2mt
    C = np.zeros((n, A.shape[0]))
    C[:, n : 2 * n] = np.linalg.inv(N)
    return A, B, C


def _zoh(A: np.ndarray, B: np.ndarray, h: float) -> tuple[np.ndarray, np.ndarray]:
    """Exact zero-order-hold discretisation over ``h``."""
    nx, nu = B.shape
    block = np.zeros((nx + nu, nx + nu))
    block[:nx, :nx], block[:nx, nx:] = A * h, B * h
    E = expm(block)
    return E[:nx, :nx], E[:nx, nx:]


@dataclass(frozen=True)
class LiftedLoop:
    """The P.D. loop over one P.D. period, broken at the commanded joint torques.

    Attributes
    ----------
    system
        python-control ``StateSpace`` (discrete, ``dt`` = one P.D. period).
        Input ``u``: the joint torques applied (held over the period, after
        the delay). Output ``y``: the torque the P.D. computes at the period's
        first tick, ``-K_D (qd_f + Lambda q)``. The loop closes with ``u = y``.
    sample
        Rows of the state giving the measured joint angles at the period's first tick.
    kp
        ``K_D Lambda`` per joint (what a step in ``q_d`` adds to the torque, per radian).
    """

    system: control.StateSpace
    sample: np.ndarray
    kp: np.ndarray

    def closed_loop_matrix(self) -> np.ndarray:
        """The one-period map of the loop closed with ``u = y`` (``D = 0``: the P.D. acts on the period's sample)."""
        return self.system.A + self.system.B @ self.system.C

    def spectral_radius(self) -> float:
        """Largest modulus of the closed loop's eigenvalues: below 1 is stable."""
        return float(np.max(np.abs(np.linalg.eigvals(self.closed_loop_matrix()))))

    def joint(self, joint: int) -> control.StateSpace:
        """The loop broken at one joint's torque, the other joints' loops closed.

        Returned as the return ratio ``L`` for negative feedback, so that
        ``control.stability_margins(L)`` gives the factor by which that
        joint's gains (``K_D`` and with it ``K_D Lambda``) can be scaled
        before the loop goes unstable.
        """
        A, B, C = self.system.A, self.system.B, self.system.C
        others = [i for i in range(self.system.ninputs) if i != joint]
        return control.ss(A + B[:, others] @ C[others], B[:, [joint]], -C[[joint]], np.zeros((1, 1)), dt=self.system.dt)

    def step(self, joint: int, amplitude: float, periods: int) -> np.ndarray:
        """Measured joint angles, per period, after a step of ``amplitude`` in one joint's ``q_d``.

        The P.D. of :class:`controllers.blocks.pd.JointPD` on position-mode sensing:
        the step adds ``Kp amplitude`` to that joint's torque and nothing to
        the velocity term. Shape ``(periods, n)``; row 0 is the sample at the step.
        """
        A_cl, B = self.closed_loop_matrix(), self.system.B
        reference = np.zeros(self.system.ninputs)
        reference[joint] = self.kp[joint] * amplitude
        x = np.zeros(A_cl.shape[0])
        out = np.zeros((periods, self.system.ninputs))
        for k in range(periods):
            out[k] = self.sample @ x
            x = A_cl @ x + B @ reference
        return out


def lifted_loop(
    robot: RobotModel, q: np.ndarray, controller: ControllerSettings, plant: PlantSettings = PlantSettings()
) -> LiftedLoop:
    """The sampled-data P.D. loop at posture ``q``, lifted over one P.D. period (see :class:`LiftedLoop`).

    The state holds the plant's, the filter's last derivative and last sample,
    and, with a delay, the command still being applied from the previous period.
    """
    n = robot.dof
    A, B, C = plant_matrices(robot, np.asarray(q, float), plant)
    h, period, delay = controller.tick, int(controller.pd_period), int(controller.delay)
    if period < 1 or not 0 <= delay <= period:
        raise ValueError(f"pd_period must be >= 1 and 0 <= delay <= pd_period, got {period}, {delay}")
    Ad, Bd = _zoh(A, B, h)
    nz = A.shape[0]
    decay = float(np.exp(-controller.bandwidth * h))
    gain = (1.0 - decay) / h
    kd, kp = controller.gains()
    # x = [z, r, m, u_old]: z the plant at the period's first tick, r and m the filter's derivative and
    # sample of the tick before, u_old the previous period's command (applied during the delay).
    nx = nz + 3 * n
    iz, ir, im, iu = slice(0, nz), slice(nz, nz + n), slice(nz + n, nz + 2 * n), slice(nz + 2 * n, nx)
    # Every quantity below is a matrix acting on the stacked vector [x; u].
    identity = np.eye(nx + n)
    command = identity[nx:]
    sample = C @ identity[iz]
    rate = decay * identity[ir] + gain * (sample - identity[im])
    output = -(kd[:, None] * rate + kp[:, None] * sample)  # the P.D. at the period's first tick
    first_sample = sample
    z = identity[iz]
    for tick in range(period):
        z = Ad @ z + Bd @ (identity[iu] if tick < delay else command)
        if tick < period - 1:  # the filter runs on every tick
            new_sample = C @ z
            rate, sample = decay * rate + gain * (new_sample - sample), new_sample
    new = np.vstack([z, rate, sample, command])
    if delay == 0:  # no command carried over: drop u_old from the state
        keep = np.r_[0 : nz + 2 * n, nx : nx + n]
        new, output, first_sample = new[: nz + 2 * n][:, keep], output[:, keep], first_sample[:, keep]
        nx = nz + 2 * n
    system = control.ss(new[:, :nx], new[:, nx:], output[:, :nx], output[:, nx:], dt=h * period)
    return LiftedLoop(system, first_sample[:, :nx], kp)


def stability_bound(
    robot: RobotModel,
    postures,
    controller: ControllerSettings,
    joint: int,
    plant: PlantSettings = PlantSettings(),
    high: float = 1024.0,
    tolerance: float = 1e-3,
) -> float:
    """The largest factor on one joint's gains (the others as given) with a stable loop at every posture.

    Bisection of the spectral radius of the closed one-period map; the factor
    multiplies that joint's ``K_D`` and so ``K_D Lambda`` too, as the
    nonlinear search of :mod:`controllers.tools.tune_pd` does. 0 if the given gains
    are already unstable at factor 0+; ``inf`` if stable up to ``high``.
    """
    base = np.ones(robot.dof) if controller.scale is None else np.asarray(controller.scale, float)

    def stable(factor: float) -> bool:
        scale = base.copy()
        scale[joint] *= factor
        settings = replace(controller, scale=scale)
        return all(lifted_loop(robot, q, settings, plant).spectral_radius() < 1.0 for q in postures)

    low, up = (1.0, 2.0) if stable(1.0) else (0.0, 1.0)
    while low >= 1.0 and stable(up):
        low, up = up, 2.0 * up
        if up > high:
            return float("inf")
    while up - low > tolerance * up and up > 1e-9:
        middle = np.sqrt(low * up) if low > 0 else up / 2
        low, up = (middle, up) if stable(middle) else (low, middle)
    return float(low)


def margins(loop: control.StateSpace, points: int = 6000, lowest_hz: float = 0.1) -> dict:
    """Gain and phase margin of a return ratio ``L`` (a discrete SISO system), from its frequency response.

    The gain margin is the factor to the nearest crossing of the negative
    real axis with ``|L| < 1`` (the factor by which the gains can grow: with
    the loop closed and stable at 1, it equals :func:`stability_bound`'s
    factor, which the tests check). The phase margin is taken at the last
    (highest) gain crossover, the one that sets the loop's bandwidth; lower
    crossovers come from the open joint's rigid-body poles. The response is
    returned too, for a Bode plot.
    """
    nyquist = np.pi / loop.dt
    omega = np.logspace(np.log10(2 * np.pi * lowest_hz), np.log10(0.9999 * nyquist), points)
    response = control.frequency_response(loop, omega)
    value = np.squeeze(response.complex)
    magnitude, phase = np.abs(value), np.angle(value)
    crossing = np.flatnonzero((np.sign(value.imag[:-1]) != np.sign(value.imag[1:])) & (value.real[:-1] < 0))
    gain_margin, phase_crossover = float("inf"), float("nan")
    for i in crossing:
        w = value.imag[i] / (value.imag[i] - value.imag[i + 1])  # where Im L = 0, linearly
        real = value.real[i] + w * (value.real[i + 1] - value.real[i])
        if -1.0 < real < 0.0 and -1.0 / real < gain_margin:
            gain_margin = -1.0 / real
            phase_crossover = omega[i] + w * (omega[i + 1] - omega[i])
    above = magnitude > 1.0
    gain_crossings = np.flatnonzero(above[:-1] != above[1:])
    phase_margin, crossover = float("nan"), float("nan")
    if gain_crossings.size:
        i = gain_crossings[-1]
        crossover = omega[i]
        phase_margin = float(np.degrees(np.angle(value[i] * np.exp(-1j * np.pi))))  # 180 + angle, wrapped
    return {
        "gain_margin": float(gain_margin),
        "phase_margin_deg": phase_margin,
        "crossover_hz": float(crossover / (2 * np.pi)),
        "phase_crossover_hz": float(phase_crossover / (2 * np.pi)),
        "frequency_hz": omega / (2 * np.pi),
        "magnitude": magnitude,
        "phase_deg": np.degrees(np.unwrap(phase)),
    }
