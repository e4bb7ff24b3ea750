"""The audit monitors' compiled tick (numba): every monitor of a case updated in one call.

Each monitor's row of ``state`` holds its figures from the last tick; the
tick writes the new ones into ``nxt`` (committed by the block's update) and
its outputs straight into the signal memory. Layouts are those of
:mod:`cosim.monitors`; ``config`` rows are ``(kind, size, held, recompute,
from_work, stored, period, offset, first_input, first_output)``, ``stored``
the number of signals that sum to a power monitor's storage.
"""

from __future__ import annotations

from .cache import use_numba_cache

use_numba_cache()  # before numba reads its settings: the compiled code goes to the user cache, not the tree

import numba  # noqa: E402

from .fused import KERNEL_SIGNATURE  # noqa: E402

BALANCE, POWER, HOLD = 0, 1, 2
S = 12  # scalar slots; vectors from here


@numba.njit(cache=True)
def _dot(memory, indices, a, b, n):
    total = 0.0
    for i in range(n):
        total += memory[indices[a + i]] * memory[indices[b + i]]
    return total


@numba.njit(cache=True)
def _balance(memory, t, row, indices, old, new):
    n, recompute, first, out = row[1], row[3], row[8], row[9]
    E, W, D = memory[indices[first]], memory[indices[first + 1]], memory[indices[first + 2]]
    e, g = first + 3, first + 3 + n
    if old[0] == 0.0:
        new[1], new[2], new[3] = E, W, D
        new[4] = new[5] = new[6] = new[8] = 0.0
        new[7] = t
    else:
        new[:S] = old[:S]
        if recompute == 1:  # trapezoidal in the power
            new[4] = old[4] + 0.5 * (old[10] + _dot(memory, indices, e, g, n)) * (t - old[9])
        elif recompute == 2:  # the held effort over the flow's integral
            work = 0.0
            for i in range(n):
                work += old[S + i] * (memory[indices[g + i]] - old[S + n + i])
            new[4] = old[4] + work
    new[0] = 1.0
    residual = (E - new[1]) - (W - new[2]) + (D - new[3])
    if abs(residual) > new[6]:
        new[6], new[7] = abs(residual), t
    new[8] = max(new[8], abs(E - new[1]), abs(W - new[2]), abs(D - new[3]))
    new[5] = max(new[5], abs(new[4] - (W - new[2])))
    new[9] = t
    if recompute == 1:
        new[10] = _dot(memory, indices, e, g, n)
    elif recompute == 2:
        for i in range(n):
            new[S + i] = memory[indices[e + i]]
            new[S + n + i] = memory[indices[g + i]]
    memory[out], memory[out + 1], memory[out + 2], memory[out + 3] = residual, new[6], new[7], new[8]
    if recompute != 0:
        memory[out + 4], memory[out + 5] = new[4], new[5]


@numba.njit(cache=True)
def _power(memory, t, row, sign, indices, old, new):
    n, held, stored, first, out = row[1], row[2], row[5], row[8], row[9]
    e, f = first, first + n
    power = sign * _dot(memory, indices, e, f, n)
    storage = 0.0
    for i in range(stored):  # the signals that sum to the storage
        storage += memory[indices[first + 2 * n + i]]
    if old[0] == 0.0:
        new[1], new[2], new[3], new[4] = t, power, 0.0, storage
        new[5] = new[7] = new[10] = 0.0
        new[6] = new[8] = new[9] = t
    else:
        new[:S] = old[:S]
        end = power
        if held:  # the effort of the last tick acted over the whole tick
            end = 0.0
            for i in range(n):
                end += old[S + i] * memory[indices[f + i]]
            end *= sign
        new[3] = old[3] + 0.5 * (old[2] + end) * (t - old[1])
        new[1], new[2] = t, power
        dissipation = new[3] - (storage - new[4])
        if dissipation >= new[5]:  # at its peak (the latest time there starts a fall's window)
            new[5], new[6] = dissipation, t
        elif new[5] - dissipation > new[7]:
            new[7], new[8], new[9] = new[5] - dissipation, new[6], t
        new[10] = max(new[10], abs(new[3]), abs(storage - new[4]))
    new[0] = 1.0
    for i in range(n):
        new[S + i] = memory[indices[e + i]]
    memory[out] = new[3]
    memory[out + 1] = new[3] - (storage - new[4])
    memory[out + 2], memory[out + 3], memory[out + 4], memory[out + 5] = new[7], new[8], new[9], new[10]


@numba.njit(cache=True)
def _hold(memory, t, row, indices, old, new):
    n, from_work, first, out = row[1], row[4], row[8], row[9]
    e, f, x = first, first + n, first + 2 * n
    m = 1 if from_work else n
    new[:] = old[:]
    if old[0] != 0.0:
        h = t - old[1]
        received = 0.0
        for i in range(m):
            step = memory[indices[x + i]] - old[S + 2 * n + i]
            received += step if from_work else old[S + i] * step
        booked = 0.0
        first_order = 0.0
        for i in range(n):
            booked += old[S + i] * old[S + n + i]
            first_order += old[S + i] * (memory[indices[f + i]] - old[S + n + i])
        first_order *= 0.5 * h
        new[2] += received - h * booked
        new[3] += received
        new[4] += first_order
        new[5] += abs(first_order)
        if abs(new[2] - new[4]) > new[6]:  # the largest departure from a correct hold, and when
            new[6], new[7] = abs(new[2] - new[4]), t
    new[0], new[1] = 1.0, t
    for i in range(n):
        new[S + i] = memory[indices[e + i]]
        new[S + n + i] = memory[indices[f + i]]
    for i in range(m):
        new[S + 2 * n + i] = memory[indices[x + i]]
    memory[out], memory[out + 1], memory[out + 2], memory[out + 3] = new[2], new[3], new[4], new[5]
    memory[out + 4], memory[out + 5] = new[6], new[7]


@numba.njit(cache=True)
def step(memory, tick, t, config, signs, indices, state, nxt):
    """Every monitor's figures at time ``t`` (master tick ``tick``) from its last ones in ``state``."""
    for k in range(config.shape[0]):
        row = config[k]
        kind, period, offset = row[0], row[6], row[7]
        if kind == BALANCE:
            _balance(memory, t, row, indices, state[k], nxt[k])
        elif kind == POWER:
            _power(memory, t, row, signs[k], indices, state[k], nxt[k])
        elif tick >= offset and (tick - offset) % period == 0:
            _hold(memory, t, row, indices, state[k], nxt[k])
        else:  # between the hold's firings its figures stay
            nxt[k, :] = state[k, :]


# The monitor block's kernel for the fused master (cosim/fused.py). floats: [tick, signs(m), state(m w),
# next(m w)]; ints: [memory, floats, ints sizes, m, w, config(m 10), indices].


@numba.njit(cache=True)
def _views(floats, ints):
    m, w = ints[3], ints[4]
    a = 1 + m
    state = floats[a : a + m * w].reshape((m, w))
    nxt = floats[a + m * w : a + 2 * m * w].reshape((m, w))
    config = ints[5 : 5 + 10 * m].reshape((m, 10))
    return floats[1:a], state, nxt, config, ints[5 + 10 * m :]


@numba.njit(cache=True)
def monitor_output(t, memory, floats, ints):
    """Every monitor's figures this tick, into ``next`` and the signal memory."""
    signs, state, nxt, config, indices = _views(floats, ints)
    step(memory, int(floats[0]), t, config, signs, indices, state, nxt)
    return 0


@numba.njit(cache=True)
def monitor_update(t, memory, floats, ints):
    """Commit the figures, count the tick."""
    _, state, nxt, _, _ = _views(floats, ints)
    state[:] = nxt
    floats[0] += 1.0
    return 0


@numba.cfunc(KERNEL_SIGNATURE, cache=True)
def monitor_output_c(t, memory, floats, ints):
    i = numba.carray(ints, (ints[2],))
    return monitor_output(t, numba.carray(memory, (i[0],)), numba.carray(floats, (i[1],)), i)


@numba.cfunc(KERNEL_SIGNATURE, cache=True)
def monitor_update_c(t, memory, floats, ints):
    i = numba.carray(ints, (ints[2],))
    return monitor_update(t, numba.carray(memory, (i[0],)), numba.carray(floats, (i[1],)), i)
