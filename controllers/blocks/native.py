"""The I/O blocks' compiled kernels: one firing of each over the signal memory and the block's own arrays.

Figure 5's 2-4 kHz blocks (trajectory, sensing, reference, P.D., motors)
each fire in a few hundred nanoseconds of arithmetic; called from Python,
each costs more in the call than in the work. Here each firing is one
numba function ``(t, memory, floats, ints)`` over the signal memory and the
block's ``floats`` (parameters and state) and ``ints`` (sizes, flags and its
ports' offsets, :func:`cosim.fused.kernel_ints`), and a C-callable twin
(``@cfunc``) that the fused master calls from its tick loop
(:mod:`cosim.fused`). The block's own ``output`` and ``update`` call the
same numba function, so both masters compute the same bits.

Imported when a run first needs it (numba with it): a block's ``reset``.
The layouts are written beside each kernel. Each ``@cfunc`` twin is written
out at module level, though they differ only in the function they call:
numba caches those on disk, while one made by a factory function is compiled
again in every process (0.1-0.2 s each, measured).
"""

from __future__ import annotations

from cosim.cache import use_numba_cache

use_numba_cache()  # before numba reads its settings

import numpy as np  # noqa: E402
from numba import carray, cfunc, njit  # noqa: E402

from cosim.fused import KERNEL_SIGNATURE  # noqa: E402


@njit(cache=True)
def sinusoid(t, omega, phase, amplitude, centre, b, bd, bdd, q_d, qd_d, qdd_d):
    """``q_d = centre + b A sin(omega t + phase)`` and its two exact derivatives, with the ramp ``b(t)``."""
    w = omega
    for i in range(q_d.shape[0]):
        angle = phase[i] + w * t
        s, c, A = np.sin(angle), np.cos(angle), amplitude[i]
        q_d[i] = centre[i] + A * b * s
        qd_d[i] = A * (bd * s + b * w * c)
        qdd_d[i] = A * (bdd * s + 2 * bd * w * c - b * w * w * s)


RATE, PREVIOUS = 0, 1  # rows of the state; of the pending firing: the next rate, the latest signal


@njit(cache=True)
def filtered_difference(motor_to_joint, theta_m, q_d, qd_d, error, started, decay, dt, state, pending, q, qd):
    """One firing of :class:`JointSensing`: ``q = inv(j2mp) theta_m`` and the filtered derivative.

    ``rate' = decay rate + (1 - decay) (signal - previous) / dt`` with
    ``signal = q`` or ``q - q_d``; ``qd`` is that rate, plus ``qd_d`` in
    error mode. The next rate and the signal go into ``pending`` for
    :meth:`JointSensing.update` to commit; ``state`` is only read.
    """
    n = q.shape[0]
    one_minus_decay = 1.0 - decay
    for i in range(n):
        angle = 0.0
        for j in range(n):
            angle += motor_to_joint[i, j] * theta_m[j]
        q[i] = angle
        signal = angle - q_d[i] if error else angle
        if started:
            pending[RATE, i] = state[RATE, i] * decay + (signal - state[PREVIOUS, i]) * one_minus_decay / dt
        else:
            pending[RATE, i] = state[RATE, i]
        pending[PREVIOUS, i] = signal
        qd[i] = pending[RATE, i] + qd_d[i] if error else pending[RATE, i]


@njit(cache=True)
def reference(
    lam,
    q,
    qd,
    q_d,
    qd_d,
    qdd_d,
    e,
    qd_r,
    qdd_r,
    s,
    filtered,
    decay,
    history,
    slot,
    stages,
    next_stages,
    latest,
    qd_f,
    qdd_r_f,
    s_f,
):
    """One firing of :class:`JointReference` in one compiled call: eqs. 2-3, and with ``filtered`` the
    anti-aliased outputs from the mean of the window (this sample and the ``window - 1`` before it, the
    oldest in ``history[slot]`` left out) through the first-order ``stages`` (read only; the next values
    go to ``next_stages`` and the sample to ``latest``, for update to commit)."""
    window, order = history.shape[0], stages.shape[0]
    for i in range(q.shape[0]):
        error = q_d[i] - q[i]
        e[i] = error
        qd_r[i] = qd_d[i] + lam[i] * error  # eq. 2: qd_r = qd_d - lam (q - q_d)
        s[i] = qd[i] - qd_r[i]  # eq. 3
        rate_error = qd[i] - qd_d[i]
        qdd_r[i] = qdd_d[i] - lam[i] * rate_error
        if not filtered:
            continue
        latest[i] = rate_error
        signal = rate_error
        if window > 1:  # summed in numpy's order: the figures stay bit-identical
            total = 0.0
            for k in range(window):
                total += history[k, i]
            signal = (total - history[slot, i] + rate_error) / window
        for stage in range(order):
            signal = decay * stages[stage, i] + (1.0 - decay) * signal
            next_stages[stage, i] = signal
        qd_f[i] = qd_d[i] + signal
        qdd_r_f[i] = qdd_d[i] - lam[i] * signal
        s_f[i] = signal - lam[i] * error


@njit(cache=True)
def _arrays(memory, floats, ints):
    """The kernel's three arrays from the C loop's pointers (their sizes lead ``ints``)."""
    i = carray(ints, (ints[2],))
    return carray(memory, (i[0],)), carray(floats, (i[1],)), i


@njit(cache=True)
def _port(memory, ints, slot, n):
    """The ``n`` values of the port whose offset is ``ints[slot]``."""
    return memory[ints[slot] : ints[slot] + n]


# --- JointSine: floats [omega, ramp, phase(n), amplitude(n), centre(n)]; ints [.., n, q_d, qd_d, qdd_d]


@njit(cache=True)
def ramp_blend(t, ramp):
    """The ramp ``10 x^3 - 15 x^4 + 6 x^5`` (x = t / ramp) and its two time derivatives (JointSine)."""
    if ramp <= 0.0 or t >= ramp:
        return 1.0, 0.0, 0.0
    if t <= 0.0:
        return 0.0, 0.0, 0.0
    x, T = t / ramp, ramp
    return (
        10 * x**3.0 - 15 * x**4.0 + 6 * x**5.0,
        (30 * x**2.0 - 60 * x**3.0 + 30 * x**4.0) / T,
        (60 * x - 180 * x**2.0 + 120 * x**3.0) / T**2.0,
    )


@njit(cache=True)
def sine_output(t, memory, floats, ints):
    """One firing of :class:`JointSine`: ``q_d`` and its two derivatives."""
    n = ints[3]
    b, bd, bdd = ramp_blend(t, floats[1])
    phase, amplitude, centre = floats[2 : 2 + n], floats[2 + n : 2 + 2 * n], floats[2 + 2 * n : 2 + 3 * n]
    q_d, qd_d, qdd_d = _port(memory, ints, 4, n), _port(memory, ints, 5, n), _port(memory, ints, 6, n)
    sinusoid(t, floats[0], phase, amplitude, centre, b, bd, bdd, q_d, qd_d, qdd_d)
    return 0


@cfunc(KERNEL_SIGNATURE, cache=True)
def sine_output_c(t, memory, floats, ints):
    return sine_output(t, *_arrays(memory, floats, ints))


# --- JointSensing: floats [decay, dt, started, motor_to_joint(n*n), state(2n), pending(2n), unused(n)];
#     ints [.., n, error, theta_m, q_d, qd_d, q, qd] (q_d, qd_d: -1 in position mode)


@njit(cache=True)
def _sensing_views(floats, n):
    a = 3 + n * n
    return (
        floats[3:a].reshape((n, n)),
        floats[a : a + 2 * n].reshape((2, n)),
        floats[a + 2 * n : a + 4 * n].reshape((2, n)),
    )


@njit(cache=True)
def sensing_output(t, memory, floats, ints):
    """One firing of :class:`JointSensing`: joint angles and the filtered derivative (pending for update)."""
    n, error = ints[3], ints[4] != 0
    motor_to_joint, state, pending = _sensing_views(floats, n)
    unused = floats[3 + n * n + 4 * n : 3 + n * n + 5 * n]
    theta_m = _port(memory, ints, 5, n)
    q_d = _port(memory, ints, 6, n) if error else unused
    qd_d = _port(memory, ints, 7, n) if error else unused
    q, qd = _port(memory, ints, 8, n), _port(memory, ints, 9, n)
    started = floats[2] != 0.0
    filtered_difference(motor_to_joint, theta_m, q_d, qd_d, error, started, floats[0], floats[1], state, pending, q, qd)
    return 0


@njit(cache=True)
def sensing_update(t, memory, floats, ints):
    """Commit the filter: the state takes what output computed."""
    n = ints[3]
    _, state, pending = _sensing_views(floats, n)
    state[:] = pending
    floats[2] = 1.0
    return 0


@cfunc(KERNEL_SIGNATURE, cache=True)
def sensing_output_c(t, memory, floats, ints):
    return sensing_output(t, *_arrays(memory, floats, ints))


@cfunc(KERNEL_SIGNATURE, cache=True)
def sensing_update_c(t, memory, floats, ints):
    return sensing_update(t, *_arrays(memory, floats, ints))


# --- JointReference: floats [decay, slot, lam(n), stages(order n), next_stages(order n), history(window n),
#     latest(n), unused(3n)]; ints [.., n, order, window, filtered, q, qd, q_d, qd_d, qdd_d, e, qd_r, qdd_r, s,
#     qd_f, qdd_r_f, s_f] (the last three -1 when unfiltered)


@njit(cache=True)
def _reference_views(floats, n, order, window):
    a = 2 + n
    b = a + order * n
    c = b + order * n
    d = c + window * n
    return (
        floats[2:a],
        floats[a:b].reshape((order, n)),
        floats[b:c].reshape((order, n)),
        floats[c:d].reshape((window, n)),
        floats[d : d + n],
        floats[d + n : d + 4 * n],
    )


@njit(cache=True)
def reference_output(t, memory, floats, ints):
    """One firing of :class:`JointReference`: eqs. 2-3 and the anti-aliased signals."""
    n, order, window, filtered = ints[3], ints[4], ints[5], ints[6] != 0
    lam, stages, next_stages, history, latest, unused = _reference_views(floats, n, order, window)
    q, qd, q_d = _port(memory, ints, 7, n), _port(memory, ints, 8, n), _port(memory, ints, 9, n)
    qd_d, qdd_d, e = _port(memory, ints, 10, n), _port(memory, ints, 11, n), _port(memory, ints, 12, n)
    qd_r, qdd_r, s = _port(memory, ints, 13, n), _port(memory, ints, 14, n), _port(memory, ints, 15, n)
    if filtered:
        qd_f, qdd_r_f, s_f = _port(memory, ints, 16, n), _port(memory, ints, 17, n), _port(memory, ints, 18, n)
    else:
        qd_f, qdd_r_f, s_f = unused[:n], unused[n : 2 * n], unused[2 * n :]
    slot = int(floats[1])
    reference(lam, q, qd, q_d, qd_d, qdd_d, e, qd_r, qdd_r, s, filtered, floats[0], history, slot, stages,
              next_stages, latest, qd_f, qdd_r_f, s_f)  # fmt: skip
    return 0


@njit(cache=True)
def reference_update(t, memory, floats, ints):
    """Commit the low pass's stages and the moving mean's newest sample."""
    n, order, window = ints[3], ints[4], ints[5]
    _, stages, next_stages, history, latest, _ = _reference_views(floats, n, order, window)
    if order:
        stages[:] = next_stages
    if window > 1:
        slot = int(floats[1])
        history[slot] = latest
        floats[1] = (slot + 1) % window
    return 0


@cfunc(KERNEL_SIGNATURE, cache=True)
def reference_output_c(t, memory, floats, ints):
    return reference_output(t, *_arrays(memory, floats, ints))


@cfunc(KERNEL_SIGNATURE, cache=True)
def reference_update_c(t, memory, floats, ints):
    return reference_update(t, *_arrays(memory, floats, ints))


# --- SlidingPD: floats [kd(n), limit(n)]; ints [.., n, limited, s, tau_ff, tau, saturated]


@njit(cache=True)
def sliding_pd_output(t, memory, floats, ints):
    """Eq. 6, ``tau = tau_ff - K_D s``, clipped to the limit (``saturated`` 1 where it clipped)."""
    n, limited = ints[3], ints[4] != 0
    s, tau_ff, tau, saturated = ints[5], ints[6], ints[7], ints[8]
    for i in range(n):
        torque = memory[tau_ff + i] - floats[i] * memory[s + i]
        if limited:
            limit = floats[n + i]
            memory[saturated + i] = 1.0 if abs(torque) > limit else 0.0
            torque = np.minimum(torque, limit)
            torque = np.maximum(torque, -limit)
        memory[tau + i] = torque
    return 0


@cfunc(KERNEL_SIGNATURE, cache=True)
def sliding_pd_output_c(t, memory, floats, ints):
    return sliding_pd_output(t, *_arrays(memory, floats, ints))


# --- JointToMotor: floats [j2mt(n*n)]; ints [.., n, tau, tau_m]


@njit(cache=True)
def joint_to_motor_output(t, memory, floats, ints):
    """``tau_m = inv(j2mp)^T tau``."""
    n, tau, tau_m = ints[3], ints[4], ints[5]
    for i in range(n):
        total = 0.0
        for j in range(n):
            total += floats[i * n + j] * memory[tau + j]
        memory[tau_m + i] = total
    return 0


@cfunc(KERNEL_SIGNATURE, cache=True)
def joint_to_motor_output_c(t, memory, floats, ints):
    return joint_to_motor_output(t, *_arrays(memory, floats, ints))


# --- AdaptiveFeedforward's 200 Hz arithmetic around the compiled recursion: the element-wise
# operations of its numpy form in the same order, one call each instead of a few numpy calls
# (about 5 us a firing, a quarter of a microsecond a Figure-5 tick).


@njit(cache=True)
def dead_zone(s, width, out):
    """``out = sign(s) max(|s| - width, 0)``: the adaptation's soft threshold on ``s``."""
    for i in range(s.shape[0]):
        out[i] = np.sign(s[i]) * np.maximum(np.abs(s[i]) - width, 0.0)


@njit(cache=True)
def adams_bashforth(integrated, rate, previous, dt, first, nonnegative):
    """One step of eq. 7's integration in place: Euler on the first step, second-order
    Adams-Bashforth after; ``previous`` takes ``rate``, and the entries ``nonnegative`` are
    clipped at zero (the ``projection = "nonnegative"`` of the block)."""
    for i in range(integrated.shape[0]):
        if first:
            integrated[i] += dt * rate[i]
        else:
            integrated[i] += dt * (1.5 * rate[i] - 0.5 * previous[i])
        previous[i] = rate[i]
    for k in nonnegative:
        integrated[k] = np.maximum(integrated[k], 0.0)
