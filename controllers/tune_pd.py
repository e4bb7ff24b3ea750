"""Search for the highest stable P.D. gain on the full plant.

The paper's baseline is "a simple P.D. with the highest possible gain". On
the cable-driven plant that bound is set by the sampled-data loop with the
transmission modes, the current loop, the velocity filter and the
zero-order holds (../shared/control-notes.md), so it is found on full
nonlinear runs of the study itself, not on a rigid-body model.

Method. The study's P.D. gains are multiplied per joint by
``scale`` (the ``blocks.<pd>.parameters.scale`` setting, a list). A run of
``--duration`` seconds is *stable* when it finishes without a non-finite
signal, its tracking error after 1 s stays under ``--max-error`` degrees, the
error does not grow (the RMS over the last second is at most 1.5 times that
over [1 s, 2 s]), and at most half of each joint torque's power (its mean
removed) lies above ``--hf`` Hz. The torque is the telling signal: an
unstable transmission-mode or sampling oscillation held small by torque
saturation barely shows in the error but fills the torque with chatter.
Each joint in turn has its scale doubled from 1 until a run is unstable, then
bisected geometrically to within 10 %, the other joints held at scale 1. The
chosen gains are the bounds times ``--margin`` (default 0.5: a gain margin
of 2, 6 dB); that combination is run once more and must be stable (if not,
all scales shrink by 0.8 until it is).

``python -m controllers.tune_pd studies/wam_pd_sine.toml [--json FILE]``
prints every trial and the result.
"""

from __future__ import annotations

import argparse
import json
import tempfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from cosim.recorder import load_log
from cosim.runner import run_study
from cosim.study import load_study

DEG = 180.0 / np.pi


@dataclass
class Trial:
    """One run of the search."""

    scale: float
    stable: bool
    reason: str
    rms_error_deg: list[float]


def _judge(log, pd_block: str, max_error_deg: float, hf_hz: float) -> tuple[bool, str]:
    t, e = log.t, log[f"{pd_block}.e"].reshape(len(log.t), -1)
    tau = log[f"{pd_block}.tau"].reshape(len(log.t), -1)
    after = t >= 1.0
    if not after.any():
        return False, "the run is shorter than 1 s"
    peak = np.max(np.abs(e[after])) * DEG
    if peak > max_error_deg:
        return False, f"error reached {peak:.3g} deg"
    end = t[-1]
    late = np.sqrt(np.mean(e[t >= end - 1.0] ** 2, axis=0))
    early = np.sqrt(np.mean(e[(t >= 1.0) & (t < 2.0)] ** 2, axis=0))
    if np.any(late > 1.5 * early + 1e-9):
        return False, f"error grows: late/early RMS {np.max(late / np.maximum(early, 1e-12)):.3g}"
    segment = tau[after] - tau[after].mean(axis=0)
    spectrum = np.abs(np.fft.rfft(segment, axis=0)) ** 2
    freqs = np.fft.rfftfreq(len(segment), d=float(np.median(np.diff(t))))
    hf = spectrum[freqs > hf_hz].sum(axis=0) / np.maximum(spectrum.sum(axis=0), 1e-30)
    if np.any(hf > 0.5):
        joint = int(np.argmax(hf))
        return False, f"joint {joint + 1}: {100 * hf[joint]:.0f} % of the torque power above {hf_hz:g} Hz"
    return True, f"torque power above {hf_hz:g} Hz at most {100 * np.max(hf):.0f} %"


def trial(study_path: Path, scale: list[float], duration: float, pd_block: str, case: str | None,
          max_error_deg: float, hf_hz: float) -> Trial:
    """Run the study once with the gains times ``scale`` and judge stability."""
    settings = [f"blocks.{pd_block}.parameters.scale={[float(x) for x in scale]!r}",
                f"study.duration={duration!r}", "record.decimation=2"]
    study = load_study(study_path, settings)
    with tempfile.TemporaryDirectory(prefix="tune-pd-") as out:
        run = run_study(study, out, [case] if case else None, progress=False, report=False)
        name = case or study.cases[0].name
        if run.error is not None:
            return Trial(scale, False, f"run failed: {str(run.error).splitlines()[0]}", [])
        log = load_log(run.logs[name])
        stable, reason = _judge(log, pd_block, max_error_deg, hf_hz)
        e = log[f"{pd_block}.e"][log.t >= 1.0]
        return Trial(scale, stable, reason, list(np.sqrt(np.mean(e**2, axis=0)) * DEG))


def search(study_path: Path, duration: float = 4.0, pd_block: str = "pd", case: str | None = None,
           max_error_deg: float = 10.0, hf_hz: float = 10.0, margin: float = 0.5,
           limit: float = 1024.0, log=print) -> dict:
    """Per-joint doubling then geometric bisection of the stable gain scales."""
    blocks = {b.name: b for b in load_study(study_path).cases[0].blocks}
    if pd_block not in blocks:
        raise SystemExit(f"{study_path} has no block '{pd_block}'")
    n = len(blocks[pd_block].parameters["kp"])
    trials: list[Trial] = []

    def test(scale: list[float]) -> bool:
        result = trial(study_path, scale, duration, pd_block, case, max_error_deg, hf_hz)
        trials.append(result)
        errors = ", ".join(f"{x:.3g}" for x in result.rms_error_deg)
        shown = ", ".join(f"{x:.3g}" for x in scale)
        log(f"scale [{shown}]: {'stable  ' if result.stable else 'UNSTABLE'} {result.reason}"
            + (f"; RMS error after 1 s [{errors}] deg" if errors else ""))
        return result.stable

    ones = [1.0] * n
    if not test(ones):
        raise SystemExit("the study's gains are unstable at scale 1: lower them first")
    bounds = []
    for joint in range(n):
        def with_joint(value: float, joint: int = joint) -> list[float]:
            return [value if i == joint else 1.0 for i in range(n)]

        low, high = 1.0, 2.0
        while test(with_joint(high)):
            low, high = high, 2 * high
            if high > limit:
                raise SystemExit(f"joint {joint + 1} still stable at scale {low}: no bound below {limit}")
        while high / low > 1.1:
            middle = float(np.sqrt(low * high))
            if test(with_joint(middle)):
                low = middle
            else:
                high = middle
        bounds.append(low)
        log(f"joint {joint + 1}: highest stable scale {low:.4g} (unstable at {high:.4g})")
    chosen = [margin * b for b in bounds]
    while not test(chosen):
        chosen = [0.8 * c for c in chosen]
    result = {"stable_bounds": bounds, "margin": margin, "chosen_scale": chosen, "duration": duration,
              "trials": [t.__dict__ for t in trials]}
    log(f"chosen scale [{', '.join(f'{c:.4g}' for c in chosen)}] = {margin} x the per-joint bounds")
    return result


def main(argv: list[str] | None = None) -> dict:
    """Command line of the search."""
    p = argparse.ArgumentParser(prog="python -m controllers.tune_pd", description=__doc__.split("\n")[0])
    p.add_argument("study")
    p.add_argument("--pd-block", default="pd")
    p.add_argument("--case")
    p.add_argument("--duration", type=float, default=4.0)
    p.add_argument("--max-error", type=float, default=10.0, help="degrees")
    p.add_argument("--hf", type=float, default=10.0, help="Hz")
    p.add_argument("--margin", type=float, default=0.5)
    p.add_argument("--json")
    args = p.parse_args(argv)
    result = search(Path(args.study), args.duration, args.pd_block, args.case, args.max_error,
                    args.hf, args.margin)
    if args.json:
        Path(args.json).write_text(json.dumps(result, indent=2) + "\n")
    return result


if __name__ == "__main__":
    main()
