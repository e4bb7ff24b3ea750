"""Joint P.D. control, the paper's baseline (section 4: "a simple P.D. with the
highest possible gain"), run at the I/O processor's 2 kHz."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from cosim.block import Block, Port, Signals
from cosim.errors import InputError


class JointPD(Block):
    """``tau = Kp (q_d - q) + Kd (qd_d - qd)``, optionally saturated per joint.

    Parameters
    ----------
    kp, kd
        Gains per joint (N.m/rad, N.m.s/rad).
    scale
        Multiplies both gains: one number, or one per joint (what the gain
        search of ``controllers.tools.tune_pd`` varies).
    torque_limit
        Joint torque saturation per joint (N.m), or None.
    """

    def __init__(
        self,
        name: str,
        *,
        kp: Sequence[float],
        kd: Sequence[float],
        scale: float | Sequence[float] = 1.0,
        torque_limit: Sequence[float] | None = None,
        **kw,
    ):
        super().__init__(name, **kw)
        kp, kd, scale = (np.asarray(v, dtype=float) for v in (kp, kd, scale))
        n = kp.size
        if (
            kp.shape != (n,)
            or kd.shape != (n,)
            or scale.size not in (1, n)
            or np.any(kp < 0)
            or np.any(kd < 0)
            or np.any(scale <= 0)
        ):
            raise InputError(
                f"{name}: kp and kd must be non-negative lists of equal length, scale positive (one number or {n})"
            )
        self.kp, self.kd = scale * kp, scale * kd
        self.limit = None if torque_limit is None else np.asarray(torque_limit, dtype=float)
        if self.limit is not None and (self.limit.shape != (n,) or np.any(self.limit <= 0)):
            raise InputError(f"{name}.torque_limit must list {n} positive values")
        self.inputs = (Port("q", n, "rad"), Port("qd", n, "rad/s"), Port("q_d", n, "rad"), Port("qd_d", n, "rad/s"))
        self.outputs = (Port("tau", n, "N.m"), Port("e", n, "rad", description="q_d - q (measured)"))

    def output(self, t: float, u: Signals, y: Signals) -> None:
        np.subtract(u.q_d, u.q, out=y.e)
        tau = self.kp * y.e + self.kd * (u.qd_d - u.qd)
        if self.limit is not None:
            np.clip(tau, -self.limit, self.limit, out=tau)
        y.tau[:] = tau
