"""The adaptation gains P of eq. 7: eq. 40 along a trajectory, and their projection on the base
parameters, built once per controller as one object (:class:`AdaptationGains`)."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal

import numpy as np

from .parameters import BaseParameters
from .slotine_li import regressors
from .tree import TreeModel

BaseGains = Literal["projected", "diagonal", "eq40"]


def eq40_gains(
    model: TreeModel, q_d, qd_d, qdd_d, times: np.ndarray, gamma: float, floor: float = 1e-14, friction_eps: float = 0.0
) -> np.ndarray:
    """Eq. 40: ``P = gamma diag[ int Y(q_d, qd_d, qd_d, qdd_d)^T Y dt ]^-1`` along a trajectory.

    Parameters
    ----------
    q_d, qd_d, qdd_d
        Callables of time giving the desired trajectory.
    times
        Sample times covering the trajectory (uniform).
    floor
        Columns whose integral is below ``floor`` times the largest are not
        excited by this trajectory (they do not enter the dynamics at all, like
        the mass of a link turning about a vertical axis through it): their gain
        is 0. The columns' scales differ by ten orders of magnitude (rotor
        inertias enter through j2mp^2), so the floor is near round-off.
    """
    dt = float(times[1] - times[0]) if len(times) > 1 else 1.0
    q, qd, qdd = (np.array([f(t) for t in times]) for f in (q_d, qd_d, qdd_d))
    Y = regressors(model, q, qd, qd, qdd, friction_eps)  # every sample's at once: (samples, n, p)
    total = np.sum(Y * Y, axis=(0, 1)) * dt
    excited = total > floor * total.max()
    P = np.zeros_like(total)
    P[excited] = gamma / total[excited]
    return P


@dataclass(frozen=True)
class AdaptationGains:
    """The gains of eq. 7's ``a_hat' = -P Y^T s``.

    Attributes
    ----------
    P
        The diagonal gains in the full parameter layout (0: not adapted). With
        base parameters, the diagonal of the matrix below in the base
        parameters' places.
    matrix
        ``M P M^T`` over the base parameters (``base_gains = "projected"``),
        else None: the rate is then ``P`` times the unit-gain rate.
    indices
        The base parameters' places in the full layout (None: the full set).
    """

    P: np.ndarray
    matrix: np.ndarray | None = None
    indices: np.ndarray | None = None
    weights: np.ndarray = field(init=False, repr=False)  # what the recursion multiplies -Y^T s by

    def __post_init__(self) -> None:
        # P itself, or (the rate then formed by the matrix) 1 where adapted.
        object.__setattr__(self, "weights", self.P if self.matrix is None else (self.P > 0).astype(float))

    @classmethod
    def of(cls, P_full: np.ndarray, base: BaseParameters | None, rule: BaseGains = "projected") -> AdaptationGains:
        """The gains for the full set (``P_full``, eq. 40), or their projection on ``base``.

        With M the base mapping and P eq. 40's gains for the full set:

        - ``"projected"``: ``M P M^T``, the rate at which the full set's law
          moves each base combination. The closed loop is the full set's
          (the full set only acts through ``M a``), with r states, not p.
        - ``"diagonal"``: the diagonal of ``M P M^T``: a group of k
          parameters adapts as fast as its k members did together.
        - ``"eq40"``: eq. 40 on the base regressor itself (its columns are
          the full one's at the base indices): a group adapts at the rate of
          a single parameter, k times slower than its members together.
        """
        if base is None:
            return cls(P_full)
        M, idx = base.mapping, base.independent
        P = np.zeros_like(P_full)
        if rule == "eq40":
            P[idx] = P_full[idx]
            return cls(P, None, idx)
        projected = (M * P_full) @ M.T
        P[idx] = np.diag(projected)
        return cls(P, projected if rule == "projected" else None, idx)

    def rate(self, weighted: np.ndarray, out: np.ndarray) -> None:
        """``out = P (-Y^T s)`` from the recursion's ``weighted`` rate (by :attr:`weights`)."""
        if self.matrix is None:
            out[:] = weighted
        else:
            out[self.indices] = self.matrix @ weighted[self.indices]

    def rate_of_unit(self, unit_rate: np.ndarray, out: np.ndarray) -> None:
        """``out = P unit_rate`` for a unit-gain rate ``-Y^T s`` formed outside the recursion."""
        if self.matrix is None:
            out[:] = self.P * unit_rate
        else:
            out[self.indices] = self.matrix @ unit_rate[self.indices]
