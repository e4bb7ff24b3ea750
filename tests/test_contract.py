"""The block contract: ``output`` writes outputs and changes no state (cosim.contract).

The check trips on blocks that break it; every block of the shipped studies keeps it, the
impedance block's contact and normal estimates included.
"""

from __future__ import annotations

import numpy as np
import pytest

from cosim.block import Block, Port, RunContext, Signals
from cosim.contract import output_violations
from cosim.diagram import Diagram
from cosim.errors import RunError
from cosim.library import Constant
from cosim.master import Master

from .conftest import STUDIES


class CountsInOutput(Block):
    """Breaks the contract: its state moves when output is called, not when update is."""

    inputs = (Port("u"),)
    outputs = (Port("y"),)

    def reset(self, ctx):
        self.total = 0.0

    def output(self, t, u, y):
        self.total += u.u[0]
        y.y[:] = self.total


class KeepsTheContract(CountsInOutput):
    """The same sum, committed by update; output only reads it."""

    output_cache = ("_pending",)

    def output(self, t, u, y):
        self._pending = self.total + u.u[0]
        y.y[:] = self._pending

    def update(self, t, u):
        self.total = self._pending


def _views(block: Block, value: float = 1.5) -> tuple[Signals, Signals]:
    u = Signals({p.name: np.full(p.size, value) for p in block.inputs})
    return u, Signals({p.name: np.zeros(p.size) for p in block.outputs})


def test_a_block_that_changes_state_in_output_is_caught():
    bad = CountsInOutput("bad")
    bad.reset(RunContext(0.0, 1e-3, 1e-3, np.random.default_rng(0)))
    problems = output_violations(bad, 0.0, *_views(bad))
    assert "output changed bad.total" in problems and "a second output call wrote another bad.y" in problems
    good = KeepsTheContract("good")
    good.reset(RunContext(0.0, 1e-3, 1e-3, np.random.default_rng(0)))
    assert output_violations(good, 0.0, *_views(good)) == []


@pytest.mark.parametrize("block, caught", [(CountsInOutput, True), (KeepsTheContract, False)])
def test_the_master_holds_blocks_to_the_contract(block, caught):
    d = Diagram()
    d.add(Constant("c", value=2.0))
    d.add(block("b"))
    d.connect("c.y", "b.u")
    if caught:
        with pytest.raises(RunError, match=r"block 'b' \(CountsInOutput\) breaks the block contract at t=0 s"):
            Master(d, 1e-3).run(0.01, check_contract=5)
    else:
        Master(d, 1e-3).run(0.01, check_contract=5)
    Master(d, 1e-3).run(0.01)  # off by default: a run as ever


def _drive_impedance(check: bool) -> list[np.ndarray]:
    """An impedance block with an estimated normal driven into contact and along the surface."""
    from controllers.blocks.impedance import ImpedanceReference
    from controllers.dynamics.kinematics import tip_state

    block = ImpedanceReference("i", lambda_=30.0, filter_lambda=100.0, normal="estimated", adapt_contact_friction=True)
    block.reset(RunContext(0.0, 5e-3, 5e-3, np.random.default_rng(0)))
    y = Signals({p.name: np.zeros(p.size) for p in block.outputs})
    q, qd = np.array([0.1, 0.7, -0.2, 1.5]), np.array([0.3, -0.2, 0.1, 0.2])
    start = tip_state(block.chain, q).position
    seen = []
    for k in range(40):
        below = 0.0 if k < 5 else 0.03  # the surface holds the tool 3 cm off x_d after 25 ms
        u = Signals(
            {
                "q": q + 1e-3 * k,
                "qd": qd,
                "x_d": start + np.array([0.002 * k, 0.0, -below]),
                "xd_d": np.array([0.4, 0.0, 0.0]),
                "xdd_d": np.zeros(3),
                "s": np.full(4, 0.01),
            }
        )
        if check:
            assert output_violations(block, 5e-3 * k, u, y) == [], k
        else:
            block.output(5e-3 * k, u, y)
        seen.append(np.concatenate([y[p.name] for p in block.outputs]))
        block.update(5e-3 * k, u)
    assert y.in_contact[0] == 1.0 and abs(np.linalg.norm(y.normal) - 1.0) < 1e-12  # in contact, normal estimated
    return seen


def test_the_impedance_block_keeps_the_contract_through_contact_and_normal_estimation():
    """Contact, the normal's low pass and mu_hat all move in update: checked at every firing, and the
    outputs equal an unchecked run's."""
    checked, plain = _drive_impedance(True), _drive_impedance(False)
    assert all(np.array_equal(a, b) for a, b in zip(checked, plain, strict=True))


@pytest.mark.slow
@pytest.mark.parametrize(
    "study, case",
    [
        ("fig5_joint_sine", "adaptive"),
        ("fig6_cartesian_square", "adaptive"),
        ("curved_surface", "adaptive"),
        ("box_push", "adaptive"),
    ],
)
def test_every_block_of_the_shipped_studies_keeps_the_contract(study, case):
    """Every block of the case, every firing of its first 0.2 s, checked by the master."""
    from cosim.runner import FmuFiles, build_case
    from cosim.study import load_study

    loaded = load_study(STUDIES / f"{study}.toml")
    spec = loaded.case(case)
    fmus = FmuFiles(loaded)
    blocks, built = build_case(loaded, spec, fmus)
    try:
        Master(built, spec.step, spec.start_time, spec.seed).run(0.2, check_contract=10**9)
    finally:
        for block in blocks:
            block.close()
        fmus.close()


@pytest.mark.slow
def test_cosim_run_check_contract_runs_a_study_held_to_the_contract(tmp_path):
    import subprocess
    import sys

    from .conftest import ROOT

    command = [sys.executable, "-m", "cosim", "run", str(STUDIES / "msd_pd.toml"), "--check-contract", "--quiet"]
    done = subprocess.run(
        [*command, "--out", str(tmp_path / "out"), "--set", "study.duration=2.5"],
        capture_output=True,
        text=True,
        cwd=ROOT,
    )
    assert done.returncode == 0, done.stderr
