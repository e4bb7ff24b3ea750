"""Null-space objectives for redundant tasks (the ``gradient`` of ``CartesianReference``).

Each function is ``grad f(q)`` for an ``f`` that eq. 27's null-space motion
``Psi = -lambda grad f`` decreases without disturbing the Cartesian task.
"""

from __future__ import annotations

from functools import cache

import numpy as np

from ..dynamics.robot_files import find_robot


@cache
def _wam():
    return find_robot("wam4")


def forearm_y(q: np.ndarray) -> float:
    """The WAM forearm's component along the base y axis (m): its axis from frame 4's origin (on the
    forearm's centre line, past the elbow's 4.5 cm offset) to the toolplate, the segment the plant's
    link capsule samples for contact (fmus/arm/sources/box.c)."""
    frames = _wam().frames(np.asarray(q, dtype=float))
    return float(frames[-1][1][1] - frames[-2][1][1])


def forearm_in_xz_plane(q: np.ndarray) -> np.ndarray:
    """``grad f`` of ``f = 1/2 forearm_y(q)^2``: keeps the WAM's forearm in a plane normal to y.

    For whole-arm pushing along y with the forearm flat on a face whose
    normal is y (line contact). Central differences, 8 forward kinematics.
    """
    q = np.asarray(q, dtype=float)
    h, grad = 1e-6, np.zeros(len(q))
    value = forearm_y(q)
    for j in range(len(q)):
        dq = np.zeros(len(q))
        dq[j] = h
        grad[j] = value * (forearm_y(q + dq) - forearm_y(q - dq)) / (2 * h)
    return grad
