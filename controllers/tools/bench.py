"""Benchmark: the compiled adaptive tick against Pinocchio's best routes, measured in the same run.

``python -m controllers.tools.bench [--json FILE] [--quick]`` times, per call:

- ``tick``: :func:`controllers.dynamics.compiled.slotine_li_tick`, the Table-1 pass
  giving both the torque ``Y a - K_D s`` and the adaptation rate ``-P Y^T s``;
- ``pin_rnea3``: Pinocchio's torque alone by three ``rnea`` calls,
  ``1/4 [rnea(q, v+v_r, 0) - rnea(q, v-v_r, 0)] + rnea(q, 0, a_r)`` (the
  Christoffel-consistent ``C(q, v) v_r`` is the symmetric part of the
  quadratic velocity term, so the polarization identity gives it);
- ``pin_regressor``: torque and adaptation from
  ``computeJointTorqueRegressor``, combined the same way, then ``Y a`` and
  ``Y^T s``.

On the WAM (links, rotors through the 2-3 differential, friction) and on
seeded random revolute chains of n = 4, 7, 16, 32, 64 bodies. Before timing,
each route's outputs are checked equal to the tick's (torque, and the
adaptation rate mapped to Pinocchio's parameter order); the bench stops if
they are not. It also measures numba's compile time in a fresh process with
an empty cache, the start-up with that cache warm, and
``study_numba_cached_s``: what a whole ``cosim run`` of the fig5 study spends
loading every compiled function it uses from the warm cache.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from ..dynamics.compiled import CompiledSlotineLi, slotine_li_tick
from ..dynamics.robot_files import find_robot
from ..dynamics.slotine_li import true_parameters
from ..dynamics.tree import from_robot, random_tree

SIZES = (4, 7, 16, 32, 64)
# Our [Jxx, Jyy, Jzz, Jxy, Jxz, Jyz, px, py, pz, m] in Pinocchio's dynamic-parameter order
# [m, px, py, pz, Ixx, Ixy, Iyy, Ixz, Iyz, Izz] (inertia about the body frame's origin), where the
# body frames coincide (no X_after).
TO_PINOCCHIO = np.array([9, 6, 7, 8, 0, 3, 1, 4, 5, 2])


def best_time(fn, calls: int, repeats: int = 5) -> float:
    """Best per-call time (µs) of ``fn`` over ``repeats`` runs of ``calls`` calls."""
    best = np.inf
    for _ in range(repeats):
        start = time.perf_counter()
        for _ in range(calls):
            fn()
        best = min(best, (time.perf_counter() - start) / calls)
    return best * 1e6


def _calls_for(n: int, per_body_us: float = 0.3, budget_us: float = 2e5) -> int:
    return max(20, int(budget_us / (1.0 + per_body_us * n)))


class Case:
    """One model with a state, the compiled controller and Pinocchio's model of its links."""

    def __init__(self, tree, seed: int):
        import pinocchio as pin

        from ..dynamics.pinocchio_model import tree_to_pinocchio

        rng = np.random.default_rng(seed)
        self.tree, self.n = tree, tree.n
        self.controller = CompiledSlotineLi(tree)
        x = self.controller.x
        x[:4] = rng.normal(size=(4, tree.n))
        x[4] = x[1] - x[2]  # s = qd - qd_r: the pass's e = v - w is its spatial form
        self.a = true_parameters(tree, friction=rng.uniform(0.1, 1.0, (tree.n, 3)))
        self.P = rng.uniform(0.5, 2.0, self.a.size)
        self.pin = pin
        self.model, self.data = tree_to_pinocchio(tree)
        # Pinocchio's joints sit before X_after (DH): its parameters are the same bodies in those frames.
        self.a_pin = np.concatenate([self.model.inertias[k + 1].toDynamicParameters() for k in range(tree.n)])
        self.a_links = self.a[: 10 * tree.n].reshape(tree.n, 10)[:, TO_PINOCCHIO].ravel()
        self.P_pin = self.P[: 10 * tree.n].reshape(tree.n, 10)[:, TO_PINOCCHIO].ravel()
        n = tree.n
        self.plus, self.minus, self.zero = np.zeros(n), np.zeros(n), np.zeros(n)

    def tick(self) -> None:
        c = self.controller
        slotine_li_tick(c.geometry, c.constants, c.x, self.a, self.P, c.out, c.work)

    def rnea3(self) -> np.ndarray:
        pin, m, d = self.pin, self.model, self.data
        q, v, v_r, a_r = self.controller.x[:4]
        np.add(v, v_r, out=self.plus)
        np.subtract(v, v_r, out=self.minus)
        tau = 0.25 * (pin.rnea(m, d, q, self.plus, self.zero) - pin.rnea(m, d, q, self.minus, self.zero))
        return tau + pin.rnea(m, d, q, self.zero, a_r)

    def regressor(self) -> tuple[np.ndarray, np.ndarray]:
        pin, m, d = self.pin, self.model, self.data
        q, v, v_r, a_r, s = self.controller.x
        np.add(v, v_r, out=self.plus)
        np.subtract(v, v_r, out=self.minus)
        Y = 0.25 * pin.computeJointTorqueRegressor(m, d, q, self.plus, self.zero)
        Y -= 0.25 * pin.computeJointTorqueRegressor(m, d, q, self.minus, self.zero)
        Y += pin.computeJointTorqueRegressor(m, d, q, self.zero, a_r)
        return Y @ self.a_pin, -self.P_pin * (Y.T @ s)

    def links_only(self) -> tuple[np.ndarray, np.ndarray]:
        """The tick's link torque and link rates (rotors and friction removed), in Pinocchio's order."""
        c, n = self.controller, self.n
        a = self.a.copy()
        a[10 * n :] = 0.0
        slotine_li_tick(c.geometry, c.constants, c.x, a, self.P, c.out, c.work)
        rate = c.rate[: 10 * n].reshape(n, 10)[:, TO_PINOCCHIO].ravel()
        return c.tau.copy(), rate

    def check(self, regressor: bool = True) -> float:
        """Largest relative difference of Pinocchio's routes from the tick; raises if above 1e-9."""
        tau, rate = self.links_only()
        gaps = [np.max(np.abs(self.rnea3() - tau)) / max(1.0, np.max(np.abs(tau)))]
        if regressor:
            tau_y, rate_y = self.regressor()
            gaps.append(np.max(np.abs(tau_y - tau)) / max(1.0, np.max(np.abs(tau))))
            if np.allclose(self.tree.X_after, np.eye(6)):  # same body frames: the rates compare entry by entry
                gaps.append(np.max(np.abs(rate_y - rate)) / max(1.0, np.max(np.abs(rate))))
            else:  # other frames (DH): compare the power s^T Y a = -sum_j rate_j a_j / P_j
                power = self.controller.x[4] @ tau
                gaps += [
                    abs(-(rate_y / self.P_pin) @ self.a_pin - power) / max(1.0, abs(power)),
                    abs(-(rate / self.P_pin) @ self.a_links - power) / max(1.0, abs(power)),
                ]
        if max(gaps) > 1e-9:
            raise SystemExit(f"error: {self.tree.name}: Pinocchio's routes differ from the tick by {max(gaps):.3g}")
        return max(gaps)


def measure(sizes=SIZES, quick: bool = False) -> dict:
    """Per-call times on the WAM and the random chains, and the ratios the issue asks for."""
    repeats = 3 if quick else 5
    wam = Case(from_robot(find_robot("wam4")), seed=0)
    wam.check()
    result = {
        "wam_tick_us": best_time(wam.tick, 20000, repeats),
        "wam_pin_rnea3_us": best_time(wam.rnea3, 5000, repeats),
        "wam_pin_regressor_us": best_time(wam.regressor, 2000, repeats),
        "n": list(sizes),
        "tick_us": [],
        "pin_rnea3_us": [],
        "pin_regressor_us": [],
    }
    for n in sizes:
        case = Case(random_tree(n, np.random.default_rng(n), prismatic=0.0, branching=False), seed=n)
        case.check()
        result["tick_us"].append(best_time(case.tick, _calls_for(n, 0.1, 4e5), repeats))
        result["pin_rnea3_us"].append(best_time(case.rnea3, _calls_for(n, 0.4, 4e5), repeats))
        result["pin_regressor_us"].append(best_time(case.regressor, _calls_for(n, 40.0, 5e5), repeats))
    at = {n: i for i, n in enumerate(sizes)}
    ratio = np.array(result["tick_us"]) / np.array(result["pin_rnea3_us"])
    if 7 in at:
        result["ratio_vs_rnea3_n7"] = float(ratio[at[7]])
        result["ratio_vs_regressor_n7"] = result["tick_us"][at[7]] / result["pin_regressor_us"][at[7]]
    if 64 in at:
        result["ratio_vs_rnea3_n64"] = float(ratio[at[64]])
    big = [i for i, n in enumerate(sizes) if 16 <= n <= 64]
    if len(big) >= 2:
        logn = np.log([sizes[i] for i in big])
        result["slope_16_64"] = float(np.polyfit(logn, np.log([result["tick_us"][i] for i in big]), 1)[0])
    return result


_START = """
import time
t0 = time.perf_counter()
import numpy as np
from controllers.dynamics.compiled import CompiledSlotineLi
from controllers.dynamics.tree import from_robot
from controllers.dynamics.robot_files import find_robot
model = from_robot(find_robot("wam4"))
t1 = time.perf_counter()
c = CompiledSlotineLi(model)        # compiles, or loads numba's cache, before its first tick
t2 = time.perf_counter()
print(t1 - t0, t2 - t1)
"""

# A whole `cosim run` of the fig5 study's adaptive case (1.05 s simulated), with
# the time spent in numba's compile-or-load of every compiled function summed.
_STUDY = """
import sys, tempfile, time
from numba.core.dispatcher import Dispatcher
spent = [0.0]
compile_for_args = Dispatcher._compile_for_args
def timed(self, *args, **kws):
    start = time.perf_counter()
    try:
        return compile_for_args(self, *args, **kws)
    finally:
        spent[0] += time.perf_counter() - start
Dispatcher._compile_for_args = timed
from cosim.cli import main
with tempfile.TemporaryDirectory() as out:
    code = main(["run", sys.argv[1], "--out", out, "--quiet", "--case", "adaptive", "--set", "study.duration=1.05"])
print(code, spent[0])
"""


def startup() -> dict:
    """numba's compile time in a first process (empty cache) and the load with the cache warm (s).

    Both are measured twice: for the time :class:`CompiledSlotineLi` takes to
    construct, which is when the pass is compiled or loaded; and for a whole
    ``cosim run`` of the fig5 study, summed over every compiled function it
    calls (the pass, the sensing filter, the trajectory).
    """
    study = str(Path(__file__).resolve().parents[1] / "studies" / "fig5_joint_sine.toml")
    with tempfile.TemporaryDirectory() as cache:
        env = dict(os.environ, NUMBA_CACHE_DIR=cache)
        runs, study_runs = [], []
        for _ in range(2):
            out = subprocess.run([sys.executable, "-c", _START], env=env, capture_output=True, text=True, check=True)
            runs.append([float(x) for x in out.stdout.split()])
        for _ in range(2):
            out = subprocess.run(
                [sys.executable, "-c", _STUDY, study], env=env, capture_output=True, text=True, check=True
            )
            code, seconds = out.stdout.split()[-2:]
            if code != "0":
                raise RuntimeError(f"cosim run {study} failed in the start-up benchmark: {out.stderr}")
            study_runs.append(float(seconds))
    return {
        "compile_first_process_s": runs[0][1],
        "first_call_cached_s": runs[1][1],
        "import_s": runs[1][0],
        "study_numba_cached_s": study_runs[1],
    }


def table(result: dict) -> str:
    """The timings as a text table."""
    lines = [
        f"{'model':>8} {'tick us':>9} {'pin rnea x3 us':>15} {'pin regressor us':>17} "
        f"{'vs rnea3':>9} {'vs regressor':>13}",
        f"{'wam4':>8} {result['wam_tick_us']:9.2f} {result['wam_pin_rnea3_us']:15.2f} "
        f"{result['wam_pin_regressor_us']:17.2f} {result['wam_tick_us'] / result['wam_pin_rnea3_us']:9.3f} "
        f"{result['wam_tick_us'] / result['wam_pin_regressor_us']:13.4f}",
    ]
    rows = zip(result["n"], result["tick_us"], result["pin_rnea3_us"], result["pin_regressor_us"], strict=True)
    for n, t, r, y in rows:
        lines.append(f"{'n=' + str(n):>8} {t:9.2f} {r:15.2f} {y:17.2f} {t / r:9.3f} {t / y:13.4f}")
    for key in (
        "ratio_vs_rnea3_n7",
        "ratio_vs_regressor_n7",
        "ratio_vs_rnea3_n64",
        "slope_16_64",
        "compile_first_process_s",
        "first_call_cached_s",
        "study_numba_cached_s",
    ):
        if key in result:
            lines.append(f"{key} = {result[key]:.4g}")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(prog="python -m controllers.tools.bench", description=__doc__.split("\n")[0])
    parser.add_argument("--json", type=Path, help="also write the figures to this JSON file")
    parser.add_argument("--quick", action="store_true", help="fewer repeats (a smoke run)")
    parser.add_argument("--no-startup", action="store_true", help="skip the compile-time measurement")
    args = parser.parse_args(argv)
    try:
        import pinocchio  # noqa: F401
    except ImportError:
        raise SystemExit("error: the benchmark needs Pinocchio: pip install -e '.[test]' (package 'pin')") from None
    result = measure(quick=args.quick)
    if not args.no_startup:
        result.update(startup())
    print(table(result))
    if args.json:
        args.json.write_text(json.dumps(result, indent=2) + "\n")


if __name__ == "__main__":
    main()
