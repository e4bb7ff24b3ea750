"""The reference study through the pytest plugin: physics asserted on its logs."""

from __future__ import annotations

import numpy as np

from .conftest import STUDIES


def test_pd_tracks_much_better_than_p(cosim_run):
    result = cosim_run(STUDIES / "msd_pd.toml")
    result.assert_ok()
    assert result.comparisons["improvement"] > 5.0
    assert result.cases["pd"].metrics["tracking_rms"] < 2e-3


def test_the_plant_conserves_energy_in_both_cases(cosim_run):
    result = cosim_run(STUDIES / "msd_pd.toml")
    for case in ("p", "pd"):
        log = result.log(case)
        E, W, D = log["plant.E"], log["plant.W"], log["plant.D"]
        assert np.all(np.diff(D) >= -1e-15)  # a damper only dissipates
        assert np.max(np.abs(E - E[0] - (W - D))) < 1e-9


def test_the_controller_runs_at_half_the_plant_rate(cosim_run):
    log = cosim_run(STUDIES / "msd_pd.toml", case="pd").log()
    u = log["controller.u"]
    assert log.tick[1] - log.tick[0] == 2  # recorded every 2 ticks, as the study says
    assert np.count_nonzero(np.diff(u)) > 0.9 * (len(u) - 1)
