"""Base (minimal) parameters: the numerical cross-check of section 2.3.

A parameter vector ``a`` (10 per link, one per rotor, 3 friction per joint:
``slotine_li.ParameterLayout``) has combinations that never affect the
torques. Stacking regressors at random states and applying QR with column
pivoting (Gautier's numerical method) finds the rank r, an independent set
of r columns, and the regrouping ``beta = a_independent + K a_dependent``,
so that ``Y a = Y_base beta`` for every state.

This module is the numerical half of issue 6: the rule-based derivation of
the paper (appendix B transfers, the reductions near the base, gravity's
direction) is to be checked against it.

``python -m controllers.parameters ROBOT_FILE [--json]`` prints the base
parameters with their grouping and the numerical rank.
"""

from __future__ import annotations

import argparse
import json
from dataclasses import dataclass

import numpy as np
import scipy.linalg

from .model import TreeModel, from_robot
from .robot import load_robot
from .slotine_li import ParameterLayout, regressor


@dataclass(frozen=True)
class BaseParameters:
    """A base set found numerically.

    Attributes
    ----------
    names
        Full parameter names.
    independent
        Indices (into the full vector) of the base parameters' leading columns.
    mapping
        (r, p) matrix: ``beta = mapping @ a``.
    """

    names: tuple[str, ...]
    independent: np.ndarray
    mapping: np.ndarray

    @property
    def count(self) -> int:
        """Number of base parameters (the numerical rank)."""
        return len(self.independent)

    def expressions(self, threshold: float = 1e-9) -> list[tuple[str, str]]:
        """``(name, expression)`` per base parameter, e.g. ``link3.Jyy + 0.3025 link4.m``."""
        out = []
        for row, j in zip(self.mapping, self.independent, strict=True):
            terms = [self.names[j]]
            for k in np.flatnonzero(np.abs(row) > threshold):
                if k != j:
                    terms.append(f"{row[k]:+.6g} {self.names[k]}")
            out.append((f"{self.names[j]}R" if len(terms) > 1 else self.names[j], " ".join(terms)))
        return out


def stacked_regressor(model: TreeModel, samples: int, rng: np.random.Generator,
                      friction_eps: float = 0.05) -> np.ndarray:
    """Regressors at random states, stacked: shape (samples * n, p)."""
    n = model.n
    rows = []
    for _ in range(samples):
        q, qd, qd_r, qdd_r = rng.uniform(-np.pi, np.pi, n), *rng.normal(0.0, 2.0, (3, n))
        rows.append(regressor(model, q, qd, qd_r, qdd_r, friction_eps))
    return np.vstack(rows)


def numerical_base(model: TreeModel, samples: int | None = None, seed: int = 0,
                   tolerance: float = 1e-8) -> BaseParameters:
    """The base parameters by QR with column pivoting of stacked regressors.

    Parameters
    ----------
    samples
        Random states (default: enough rows for three times the parameters).
    tolerance
        A pivot below ``tolerance`` times the largest is taken as zero.
    """
    layout = ParameterLayout(model.n, len(model.rotor_inertia))
    p = layout.size
    samples = samples or max(10, int(np.ceil(3 * p / model.n)))
    W = stacked_regressor(model, samples, np.random.default_rng(seed))
    norms = np.linalg.norm(W, axis=0)
    # Columns that vanish identically (a parameter that never enters, like the
    # mass of a link turning about a fixed vertical axis) carry only round-off;
    # drop them before scaling, or the scaling would make their noise look real.
    live = np.flatnonzero(norms > 1e-12 * norms.max())
    scale = norms[live]  # the others are scaled to unit norm: their sizes differ by orders of magnitude
    _, R, order = scipy.linalg.qr(W[:, live] / scale, mode="economic", pivoting=True)
    diagonal = np.abs(np.diag(R))
    rank = int(np.sum(diagonal > tolerance * diagonal[0]))
    K = scipy.linalg.solve_triangular(R[:rank, :rank], R[:rank, rank:])  # in scaled columns
    independent, dependent = live[order[:rank]], live[order[rank:]]
    mapping = np.zeros((rank, p))
    mapping[np.arange(rank), independent] = 1.0
    # beta_i (scaled) = a_i s_i + sum_j K_ij a_j s_j  ->  divide by s_i
    mapping[:, dependent] = K * scale[order[rank:]][None, :] / scale[order[:rank]][:, None]
    order = np.argsort(independent)
    return BaseParameters(tuple(layout.names()), independent[order], mapping[order])


def main(argv: list[str] | None = None) -> dict:
    """Print a robot file's base parameters and the numerical rank."""
    p = argparse.ArgumentParser(prog="python -m controllers.parameters", description=__doc__.split("\n")[0])
    p.add_argument("robot_file")
    p.add_argument("--json", action="store_true")
    p.add_argument("--no-rotors", action="store_true", help="leave the rotor inertias out")
    args = p.parse_args(argv)
    tree = from_robot(load_robot(args.robot_file))
    if args.no_rotors:
        from dataclasses import replace

        tree = replace(tree, rotor_map=np.zeros((0, tree.n)), rotor_inertia=np.zeros(0))
    base = numerical_base(tree)
    layout = ParameterLayout(tree.n, len(tree.rotor_inertia))
    friction = sum(1 for j in base.independent if j >= 10 * tree.n + layout.rotors)
    result = {"count": None, "rules": "not implemented yet (issue 6)", "numerical_rank": base.count,
              "inertial": base.count - friction, "friction": friction,
              "parameters": [{"name": n, "expression": e} for n, e in base.expressions()]}
    if args.json:
        print(json.dumps(result, indent=2))
        return result
    print(f"{args.robot_file}: numerical rank {base.count} = {result['inertial']} inertial "
          f"(links{'' if args.no_rotors else ' and rotors'}) + {friction} friction")
    for name, expression in base.expressions():
        print(f"  {name:<16} = {expression}")
    return result


if __name__ == "__main__":
    main()
