"""The highest stable P.D. gain: found by analysis, checked by simulation.

The paper's baseline is "a simple P.D. with the highest possible gain". On
the cable-driven plant that bound is set by the sampled-data loop with the
transmission modes, the current loop, the velocity filter and the
zero-order hold (../shared/control-notes.md), not by the rigid-body model.
This tool finds it twice, independently:

- **by analysis**: the loop linearised with python-control
  (:mod:`controllers.analysis.pd_loop`), built from the study's own settings (plant
  parameters, sensing bandwidth, master step, P.D. period), at postures
  along the study's sinusoid and at each ``--payload``: per joint, the
  largest factor on its gains (the other joints at scale 1) for which every
  closed loop is stable;
- **by simulation**: full nonlinear runs of the study. Each joint in turn
  has its scale doubled from 1 until a run is *unstable*, then bisected
  geometrically to within 10 %, the other joints at scale 1. A run is
  unstable when it fails (a non-finite signal), when its error after 1 s
  exceeds ``--max-error`` degrees or grows (the RMS over the last second
  above 1.5 times that over [1 s, 2 s]), or when a joint's torque limit
  clips an oscillation: the torque reaches the limit and more than half
  of its power (mean removed) lies above ``--hf`` Hz. An unstable mode
  grows until the limit holds it in a limit cycle; a stable loop near its
  margin only amplifies the resolvers' quantization noise, which can fill
  the torque spectrum without ever reaching the limit. (With no torque
  limit, more than half of the torque power above ``--hf`` Hz counts.)

The chosen gains are ``--margin`` (default 0.8) times the analytic bound of
each joint; that combination is run once more and must be stable (if not,
all scales shrink by 0.95 until it is). ``--report DIR`` writes
``tune_pd.md`` with both bounds, the margins and the slowest closed-loop
poles at the chosen gains, and a Bode plot of each joint's loop with its
gain and phase margin.

``python -m controllers.tools.tune_pd studies/wam_pd_sine.toml [--payload 3] [--json FILE] [--report DIR]``
"""

from __future__ import annotations

import argparse
import json
import tempfile
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from cosim.runner import run_study
from cosim.study import CaseConfig, load_study

from ..analysis.pd_loop import ControllerSettings, LiftedLoop, PlantSettings, lifted_loop, margins, stability_bound
from ..dynamics.robot_files import find_robot

DEG = 180.0 / np.pi


@dataclass
class Trial:
    """One run of the search."""

    scale: list[float]
    stable: bool
    reason: str
    rms_error_deg: list[float]


def _high_frequency_share(tau: np.ndarray, dt: float, hf_hz: float) -> np.ndarray:
    """Per joint, the share of the torque's power (mean removed) above ``hf_hz``."""
    segment = tau - tau.mean(axis=0)
    spectrum = np.abs(np.fft.rfft(segment, axis=0)) ** 2
    freqs = np.fft.rfftfreq(len(segment), d=dt)
    return spectrum[freqs > hf_hz].sum(axis=0) / np.maximum(spectrum.sum(axis=0), 1e-30)


def _judge(log, pd_block: str, max_error_deg: float, hf_hz: float, torque_limit: np.ndarray | None) -> tuple[bool, str]:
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
    hf = _high_frequency_share(tau[after], float(np.median(np.diff(t))), hf_hz)
    if torque_limit is None:
        oscillating = hf > 0.5
    else:
        clipped = np.max(np.abs(tau[after]), axis=0) >= torque_limit * (1.0 - 1e-9)
        oscillating = clipped & (hf > 0.5)
    if np.any(oscillating):
        joint = int(np.argmax(np.where(oscillating, hf, -1.0)))
        what = "" if torque_limit is None else "the torque limit clips an oscillation: "
        return False, f"joint {joint + 1}: {what}{100 * hf[joint]:.0f} % of the torque power above {hf_hz:g} Hz"
    return True, f"torque power above {hf_hz:g} Hz at most {100 * np.max(hf):.0f} %"


def _pd_spec(case: CaseConfig, pd_block: str):
    blocks = {b.name: b for b in case.blocks}
    if pd_block not in blocks:
        raise SystemExit(f"the study has no block '{pd_block}'")
    spec = blocks[pd_block]
    if not {"kp", "kd"} <= set(spec.parameters):
        raise SystemExit(f"block '{pd_block}' is not a JointPD (kp, kd and scale are what the search varies)")
    return blocks, spec


def trial(
    study_path: Path,
    scale: list[float],
    duration: float,
    pd_block: str,
    case: str | None,
    max_error_deg: float,
    hf_hz: float,
) -> Trial:
    """Run the study once with the gains times ``scale`` and judge stability."""
    settings = [
        f"blocks.{pd_block}.parameters.scale={[float(x) for x in scale]!r}",
        f"study.duration={duration!r}",
        "record.decimation=2",
    ]
    study = load_study(study_path, settings)
    name = case or study.cases[0].name
    _, spec = _pd_spec(next(c for c in study.cases if c.name == name), pd_block)
    limit = spec.parameters.get("torque_limit")
    with tempfile.TemporaryDirectory(prefix="tune-pd-") as out:
        result = run_study(study, out, [name], progress=False, report=False)
        if result.error is not None:
            return Trial(list(scale), False, f"run failed: {result.error.splitlines()[0]}", [])
        log = result.log(name)
        stable, reason = _judge(
            log, pd_block, max_error_deg, hf_hz, None if limit is None else np.asarray(limit, float)
        )
        e = log[f"{pd_block}.e"][log.t >= 1.0]
        return Trial(list(scale), stable, reason, list(np.sqrt(np.mean(e**2, axis=0)) * DEG))


# ---------------------------------------------------------------- the analysis


@dataclass(frozen=True)
class LoopSetup:
    """What the linear model takes from a study: the arm, the P.D. at scale 1, the plant, the postures."""

    robot_name: str
    controller: ControllerSettings
    plant: PlantSettings
    postures: tuple[np.ndarray, ...]


def loop_setup(
    study_path: Path, pd_block: str = "pd", case: str | None = None, postures_per_cycle: int = 8
) -> LoopSetup:
    """The linear model's settings from a study whose P.D. is a JointPD fed by JointSensing.

    ``K_D = kd``, ``Lambda = kp / kd`` (scale 1); the sensing block's
    bandwidth; the master step and the P.D.'s period; the plant's parameters
    where the study sets them (robot-file values otherwise); postures at
    ``postures_per_cycle`` phases of the trajectory's sinusoid.
    """
    study = load_study(study_path)
    config = next(c for c in study.cases if c.name == (case or study.cases[0].name))
    blocks, spec = _pd_spec(config, pd_block)
    kp, kd = (np.asarray(spec.parameters[k], float) for k in ("kp", "kd"))
    plant = next((b for b in config.blocks if b.fmu is not None), None)
    if plant is None:
        raise SystemExit("the study has no plant FMU")
    sensing = next((b for b in blocks.values() if b.type.endswith("JointSensing")), None)
    trajectory = next((b for b in blocks.values() if b.type.endswith("JointSine")), None)
    if sensing is None or trajectory is None:
        raise SystemExit("the analysis needs a JointSensing and a JointSine block in the study")
    name = str(sensing.parameters.get("robot", plant.fmu))
    arm = find_robot(name)
    bandwidth = float(sensing.parameters.get("bandwidth", 1000.0))
    controller = ControllerSettings(
        kd=kd, lambda_=kp / kd, bandwidth=bandwidth, tick=config.step, pd_period=spec.period
    )
    p = plant.parameters
    plant_settings = PlantSettings(
        payload_mass=float(p.get("payload_mass", 0.0)),
        cable_stiffness=p.get("cable_stiffness"),
        cable_damping=p.get("cable_damping"),
        motor_viscous=p.get("motor_viscous"),
        joint_viscous=p.get("joint_viscous"),
        current_loop_bandwidth=None if "current_loop_bandwidth" not in p else float(p["current_loop_bandwidth"]),
    )
    centre = np.asarray(trajectory.parameters.get("centre", arm.data["postures"]["sine_centre"]), float)
    amplitude = np.broadcast_to(np.asarray(trajectory.parameters.get("amplitude", np.pi / 4), float), centre.shape)
    phases = np.linspace(0.0, 2 * np.pi, postures_per_cycle, endpoint=False)
    return LoopSetup(name, controller, plant_settings, tuple(centre + amplitude * np.sin(ph) for ph in phases))


def analytic_bounds(setup: LoopSetup, payloads: list[float]) -> np.ndarray:
    """Per joint, the largest stable scale over the postures and payloads (the others at scale 1)."""
    arm = find_robot(setup.robot_name)
    start = replace(setup.controller, scale=np.ones(arm.dof))
    return np.array(
        [
            min(stability_bound(arm, setup.postures, start, j, replace(setup.plant, payload_mass=m)) for m in payloads)
            for j in range(arm.dof)
        ]
    )


def analysis_at(setup: LoopSetup, scale: np.ndarray, payload: float) -> tuple[LiftedLoop, list[dict]]:
    """The loop at the sinusoid's centre with the given scale, and each joint's margins."""
    arm = find_robot(setup.robot_name)
    centre = np.mean(setup.postures, axis=0)
    loop = lifted_loop(
        arm,
        centre,
        replace(setup.controller, scale=np.asarray(scale, float)),
        replace(setup.plant, payload_mass=payload),
    )
    return loop, [margins(loop.joint(j)) for j in range(arm.dof)]


def slowest_modes(loop: LiftedLoop, count: int = 6) -> list[tuple[float, float]]:
    """``(frequency Hz, damping ratio)`` of the closed loop's oscillatory modes, least damped first."""
    z = np.linalg.eigvals(loop.closed_loop_matrix()).astype(complex)
    s = np.log(z[np.abs(z) > 0]) / loop.system.dt
    oscillatory = s[s.imag > 1e-6]
    ordered = sorted(oscillatory, key=lambda x: -x.real / abs(x))
    return [(abs(x) / (2 * np.pi), float(-x.real / abs(x))) for x in ordered[:count]]


def write_report(folder: Path, study_path: Path, result: dict, setup: LoopSetup) -> Path:
    """``tune_pd.md`` and ``bode_joint<k>.png`` in ``folder``: the bounds, and the loop at the chosen gains
    (margins and Bode plots at the heaviest payload analysed, the least damped modes at each)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    folder.mkdir(parents=True, exist_ok=True)
    chosen, heaviest = np.asarray(result["chosen_scale"]), max(result["payloads"])
    loop, joint_margins = analysis_at(setup, chosen, heaviest)
    n = len(joint_margins)
    lines = [
        f"# P.D. gain bounds for {study_path}",
        "",
        f"Lambda = K_P / K_D = {np.round(setup.controller.lambda_, 2).tolist()} 1/s; velocity filter "
        f"{setup.controller.bandwidth:g} rad/s; tick {setup.controller.tick:g} s, P.D. every "
        f"{setup.controller.pd_period} ticks; payloads analysed {result['payloads']} kg.",
        "",
        f"Margins at the chosen gains, at the sinusoid's centre with {heaviest:g} kg:",
        "",
        "| joint | analytic bound | nonlinear bound (unstable at) | nonlinear / analytic | chosen scale |"
        " K_D (N.m.s/rad) | gain margin | phase margin | at (Hz) |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    simulated = bool(result.get("nonlinear_bounds"))
    for j in range(n):
        m = joint_margins[j]
        if simulated:
            nonlinear = (
                f"{result['nonlinear_bounds'][j]:.4g} ({result['nonlinear_unstable_at'][j]:.4g}) | "
                f"{result['agreement'][j]:.3f}"
            )
        else:
            nonlinear = "not run | -"
        lines.append(
            f"| {j + 1} | {result['analytic_bounds'][j]:.4g} | {nonlinear} | "
            f"{result['chosen_scale'][j]:.4g} | {result['chosen_kd'][j]:.4g} | {m['gain_margin']:.3g} | "
            f"{m['phase_margin_deg']:.1f} deg | {m['crossover_hz']:.0f} |"
        )
    lines += [
        "",
        f"Chosen: {result['margin']} x the analytic bound per joint; run together: {result['check']}.",
        "",
        "Least damped closed-loop modes at the chosen gains (sinusoid centre):",
        "",
    ]
    for payload in result["payloads"]:
        modes = slowest_modes(analysis_at(setup, chosen, payload)[0])
        lines.append(f"- {payload:g} kg: " + ", ".join(f"{f:.1f} Hz (damping {z:.3f})" for f, z in modes))
    lines.append("")
    for j in range(n):
        m = joint_margins[j]
        fig, (ax_mag, ax_phase) = plt.subplots(2, 1, sharex=True, figsize=(7, 5))
        ax_mag.semilogx(m["frequency_hz"], 20 * np.log10(np.maximum(m["magnitude"], 1e-12)))
        ax_mag.axhline(0.0, color="k", lw=0.5)
        ax_mag.set_ylabel("|L| (dB)")
        ax_mag.set_title(
            f"joint {j + 1} ({heaviest:g} kg): loop broken at its torque, the others closed; "
            f"GM {m['gain_margin']:.3g}, PM {m['phase_margin_deg']:.1f} deg",
            fontsize=9,
        )
        ax_phase.semilogx(m["frequency_hz"], m["phase_deg"])
        ax_phase.axhline(-180.0, color="k", lw=0.5)
        ax_phase.set_ylabel("phase (deg)")
        ax_phase.set_xlabel("Hz")
        for ax in (ax_mag, ax_phase):
            ax.axvline(m["crossover_hz"], color="C1", lw=0.8, ls="--")
            ax.axvline(m["phase_crossover_hz"], color="C2", lw=0.8, ls=":")
        fig.tight_layout()
        name = f"bode_joint{j + 1}.png"
        fig.savefig(folder / name, dpi=110)
        plt.close(fig)
        lines.append(f"![joint {j + 1}]({name})")
    path = folder / "tune_pd.md"
    path.write_text("\n".join(lines) + "\n")
    return path


# ---------------------------------------------------------------- the search


def round_up(values: np.ndarray, digits: int = 4) -> np.ndarray:
    """Each value rounded up to ``digits`` significant figures: gains copied from the printout stay at or
    above the chosen fraction of their bound."""
    values = np.asarray(values, dtype=float)
    scale = 10.0 ** (digits - 1 - np.floor(np.log10(np.abs(values))))
    return np.ceil(values * scale) / scale


def nonlinear_bounds(study_path: Path, n: int, test, limit: float) -> tuple[list[float], list[float]]:
    """Per joint, doubling then geometric bisection to 10 %: ``(highest stable, lowest unstable)``."""
    bounds, unstable = [], []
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
            low, high = (middle, high) if test(with_joint(middle)) else (low, middle)
        bounds.append(low)
        unstable.append(high)
    return bounds, unstable


def search(
    study_path: Path,
    duration: float = 4.0,
    pd_block: str = "pd",
    case: str | None = None,
    max_error_deg: float = 10.0,
    hf_hz: float = 10.0,
    margin: float = 0.8,
    payloads: list[float] | None = None,
    simulate: bool = True,
    limit: float = 1024.0,
    log=print,
) -> dict:
    """Analytic bounds, the nonlinear search beside them, and the chosen scales."""
    setup = loop_setup(study_path, pd_block, case)
    n = len(setup.controller.kd)
    payloads = sorted({setup.plant.payload_mass, *(payloads or [])})
    trials: list[Trial] = []

    def test(scale: list[float]) -> bool:
        result = trial(study_path, scale, duration, pd_block, case, max_error_deg, hf_hz)
        trials.append(result)
        errors = ", ".join(f"{x:.3g}" for x in result.rms_error_deg)
        shown = ", ".join(f"{x:.3g}" for x in scale)
        log(
            f"scale [{shown}]: {'stable  ' if result.stable else 'UNSTABLE'} {result.reason}"
            + (f"; RMS error after 1 s [{errors}] deg" if errors else "")
        )
        return result.stable

    analytic = analytic_bounds(setup, payloads)
    log(
        f"analytic bounds (python-control, {len(setup.postures)} postures, payloads {payloads} kg): "
        f"[{', '.join(f'{b:.4g}' for b in analytic)}]"
    )
    result = {"analytic_bounds": analytic.tolist(), "payloads": payloads, "margin": margin, "duration": duration}
    if simulate:
        if not test([1.0] * n):
            raise SystemExit("the study's gains are unstable at scale 1: lower them first")
        stable, unstable = nonlinear_bounds(study_path, n, test, limit)
        result.update(
            nonlinear_bounds=stable,
            nonlinear_unstable_at=unstable,
            agreement=[s / a for s, a in zip(stable, analytic, strict=True)],
        )
        for j in range(n):
            log(
                f"joint {j + 1}: analytic bound {analytic[j]:.4g}, nonlinear {stable[j]:.4g} (unstable at "
                f"{unstable[j]:.4g}): nonlinear / analytic = {stable[j] / analytic[j]:.3f}"
            )
    chosen = margin * analytic
    if simulate:
        while not test(list(chosen)):
            chosen = 0.95 * chosen
        result["check"] = trials[-1].reason
    else:
        result["check"] = "not simulated"
    kd = round_up(chosen * setup.controller.kd)
    result.update(chosen_scale=chosen.tolist(), chosen_kd=kd.tolist(), trials=[t.__dict__ for t in trials])
    log(
        f"chosen scale [{', '.join(f'{c:.4g}' for c in chosen)}] = {chosen[0] / analytic[0]:.3g} x the analytic "
        f"bounds: K_D = [{', '.join(f'{k:.4g}' for k in kd)}] N.m.s/rad (rounded up)"
    )
    return result


def main(argv: list[str] | None = None, prog: str = "python -m controllers.tools.tune_pd") -> dict:
    """Command line of the search.

    ``prog``: the name the help gives (``cosim tune-pd`` runs it too).
    """
    p = argparse.ArgumentParser(prog=prog, description=__doc__.split("\n")[0])
    p.add_argument("study")
    p.add_argument("--pd-block", default="pd")
    p.add_argument("--case")
    p.add_argument("--duration", type=float, default=4.0, help="seconds per nonlinear run")
    p.add_argument("--max-error", type=float, default=10.0, help="degrees")
    p.add_argument("--hf", type=float, default=10.0, help="Hz")
    p.add_argument("--margin", type=float, default=0.8, help="chosen gains = margin x analytic bound")
    p.add_argument(
        "--payload",
        type=float,
        action="append",
        default=[],
        help="also analyse at this payload (kg); the bound is the lowest",
    )
    p.add_argument("--no-simulation", action="store_true", help="the analysis only")
    p.add_argument("--json")
    p.add_argument("--report", help="folder for tune_pd.md and the Bode plots")
    args = p.parse_args(argv)
    study = Path(args.study)
    result = search(
        study,
        args.duration,
        args.pd_block,
        args.case,
        args.max_error,
        args.hf,
        args.margin,
        args.payload,
        not args.no_simulation,
    )
    if args.report:
        setup = loop_setup(study, args.pd_block, args.case)
        print(f"report: {write_report(Path(args.report), study, result, setup)}")
    if args.json:
        Path(args.json).write_text(json.dumps(result, indent=2) + "\n")
    return result


if __name__ == "__main__":
    main()
