"""Model exchange: an FMU's continuous states integrated inside its block, one period per firing.

The master holds every input of a block constant over its period (a zero-order
hold), so a model-exchange FMU is a plant like any co-simulation one: each
firing integrates its states from ``t`` to ``t + period*h`` with the inputs of
``t``. The solver is the CVode that FMPy bundles (BDF with a dense Newton
solver and root finding): it is what ``fmpy.simulate_fmu`` uses, it handles
stiff plants that a fixed-step explicit method would need tiny steps for, and
its root finding locates state events to the solver's tolerance instead of to
a step. Events follow FMI 2.0 section 3.2.3 and FMI 3.0 section 3.3:

- a state event (an event indicator changes sign), a time event (the FMU's
  ``nextEventTime``) or a step event (``completedIntegratorStep``) stops the
  integration there; the FMU then enters event mode and updates its discrete
  states until it needs no more, and the solver restarts from the new state;
- a change of the held inputs is an input event at the firing's start: the
  right-hand side jumps there, so the solver restarts instead of carrying its
  multistep history across the jump (as FMPy does at an input table's step);
- an FMU that asks to end the simulation ends the run at that instant.
"""

from __future__ import annotations

import ctypes
from dataclasses import dataclass

import numpy as np

from ..errors import FmuStatusError, InputError

# CVode's return flags (cvode.h)
_CV_TSTOP_RETURN = 1
_CV_ROOT_RETURN = 2
# The most event iterations at one instant, and events in one period, before a run is stopped:
# more means the FMU chatters (a Zeno ball, an indicator that never settles).
MAX_EVENT_ITERATIONS = 100
MAX_EVENTS_PER_PERIOD = 1000
SOLVER_KEYS = ("relative_tolerance", "max_step")


@dataclass(frozen=True)
class SolverSettings:
    """CVode's settings for one block.

    Attributes
    ----------
    relative_tolerance
        Relative tolerance; the absolute one is this times each state's
        nominal value (FMPy's rule). The default is the model description's
        ``DefaultExperiment`` tolerance, else 1e-6.
    max_step
        Longest internal step (s); CVode also never steps past a period's end.
    """

    relative_tolerance: float
    max_step: float = float("inf")


def solver_settings(table: dict | None, default_tolerance: float | None) -> SolverSettings:
    """A block's ``solver`` table checked: known keys, positive finite numbers."""
    table = dict(table or {})
    unknown = sorted(set(table) - set(SOLVER_KEYS))
    if unknown:
        raise InputError(f"solver.{unknown[0]}: unknown key (known: {', '.join(SOLVER_KEYS)})")
    for name, value in table.items():
        number = isinstance(value, int | float) and not isinstance(value, bool)
        if not number or not value > 0 or (name == "relative_tolerance" and not np.isfinite(value)):
            raise InputError(f"solver.{name}: expected a positive number, got {value!r}")
    tolerance = table.get("relative_tolerance", default_tolerance or 1e-6)
    return SolverSettings(float(tolerance), float(table.get("max_step", float("inf"))))


class _Calls:
    """The FMU's model-exchange C functions, bound once with their argument types."""

    def __init__(self, dll: ctypes.CDLL, version: int):
        real_p, size = ctypes.POINTER(ctypes.c_double), ctypes.c_size_t
        names = {
            "set_time": ("SetTime", [ctypes.c_void_p, ctypes.c_double]),
            "set_x": ("SetContinuousStates", [ctypes.c_void_p, real_p, size]),
            "get_x": ("GetContinuousStates", [ctypes.c_void_p, real_p, size]),
            "get_dx": (
                "GetDerivatives" if version == 2 else "GetContinuousStateDerivatives",
                [ctypes.c_void_p, real_p, size],
            ),
            "get_z": ("GetEventIndicators", [ctypes.c_void_p, real_p, size]),
            "get_nominals": ("GetNominalsOfContinuousStates", [ctypes.c_void_p, real_p, size]),
        }
        for attr, (name, argtypes) in names.items():
            fn = getattr(dll, f"fmi{version}{name}")
            fn.argtypes, fn.restype = argtypes, ctypes.c_int
            setattr(self, attr, fn)


class ModelExchange:
    """One model-exchange FMU instance's solver and event loop.

    Parameters
    ----------
    fmu
        FMPy's ``FMU2Model`` or ``FMU3Model``, instantiated and initialized.
    dll
        The FMU's loaded library (for the per-step calls).
    version
        2 or 3.
    nx, nz
        Continuous states and event indicators.
    needs_step_event
        The FMU wants ``completedIntegratorStep`` after each integrator step.
    settings
        CVode's tolerance and longest step.
    name
        The block's name, for messages.
    """

    def __init__(self, fmu, dll, version: int, nx: int, nz: int, needs_step_event: bool, settings, name: str):
        self.fmu, self.version, self.name = fmu, version, name
        self.nx, self.nz = nx, nz
        self.needs_step_event = needs_step_event
        self.settings = settings
        self._calls = _Calls(dll, version)
        self._comp = ctypes.c_void_p(fmu.component)
        self._solver = None
        self._failure: str | None = None
        self.next_event: float | None = None

    # --- events ---------------------------------------------------------------

    def start(self, t0: float) -> bool:
        """After initialization: the first event iteration, continuous-time mode, a fresh solver.

        Returns whether the FMU ended the simulation during it.
        """
        terminated = self._iterate(t0)  # exitInitializationMode left the FMU in event mode
        if terminated:
            return True
        self.fmu.enterContinuousTimeMode()
        self._solver = self._new_solver(t0)
        return False

    def event(self, t: float, set_inputs=None) -> bool:
        """An event at ``t``: event mode, ``set_inputs()`` (an input event), the discrete update, back to
        continuous time with the solver restarted. Returns whether the FMU ended the simulation."""
        self.fmu.enterEventMode()
        if set_inputs is not None:
            set_inputs()
        if self._iterate(t):
            return True
        self.fmu.enterContinuousTimeMode()
        self._solver.reset(t)
        return False

    def _iterate(self, t: float) -> bool:
        """Update discrete states until the FMU needs no more (FMI's fixed-point iteration)."""
        update = self.fmu.newDiscreteStates if self.version == 2 else self.fmu.updateDiscreteStates
        for _ in range(MAX_EVENT_ITERATIONS):
            needed, terminate, _, _, defined, next_time = update()
            if terminate:
                return True
            if not needed:
                self.next_event = float(next_time) if defined else None
                return False
        raise FmuStatusError(
            f"FMU {self.name}: its discrete states did not settle after {MAX_EVENT_ITERATIONS} event "
            f"iterations at t={t:.6g} s",
            time=t,
        )

    # --- integration ----------------------------------------------------------

    def advance(self, t: float, t_end: float) -> float | None:
        """Integrate from ``t`` to ``t_end``, handling the events on the way.

        Returns None, or the time at which the FMU ended the simulation.
        """
        time, events = t, 0
        while not _reached(time, t_end):
            target = t_end
            if self.next_event is not None and self.next_event < target and not _reached(self.next_event, t_end):
                target = max(self.next_event, time)
            state_event, time = self._step(time, target)
            self._check(self._calls.set_time, "setTime", ctypes.c_double(time), t=time)
            step_event = terminate = False
            if self.needs_step_event:
                step_event, terminate = self.fmu.completedIntegratorStep()
                if terminate:
                    return time
            time_event = self.next_event is not None and _reached(time, self.next_event)
            if state_event or time_event or step_event:
                events += 1
                if events > MAX_EVENTS_PER_PERIOD:
                    raise FmuStatusError(
                        f"FMU {self.name}: more than {MAX_EVENTS_PER_PERIOD} events between t={t:.6g} s and "
                        f"{t_end:.6g} s (chattering: a Zeno model, or an event indicator that never settles)",
                        time=time,
                    )
                if self.event(time):
                    return time
        return None

    def _step(self, t: float, target: float) -> tuple[bool, float]:
        """One CVode call up to ``target`` (never past it): (a root was found, the time reached)."""
        solver = self._solver
        self._failure = None
        _set_stop_time(solver.cvode_mem, target)
        if not solver.discrete:
            solver.get_x(solver.px, solver.nx)
        reached = ctypes.c_double(0.0)
        from fmpy.sundials import CV_NORMAL, CVode

        flag = CVode(solver.cvode_mem, target, solver.x, ctypes.byref(reached), CV_NORMAL)
        if not solver.discrete:
            solver.set_x(solver.px, solver.nx)
        if flag < 0:
            cause = self._failure or "CVode: " + (solver.error_info[3] if solver.error_info else f"flag {flag}")
            raise FmuStatusError(
                f"FMU {self.name}: integration failed between t={t:.6g} s and {target:.6g} s: {cause}", time=t
            )
        return flag == _CV_ROOT_RETURN, reached.value if flag in (_CV_TSTOP_RETURN, _CV_ROOT_RETURN) else target

    def _new_solver(self, t0: float):
        from fmpy.sundials import CVodeSolver

        calls = self._calls
        block = self

        class _Solver(CVodeSolver):
            """FMPy's CVode set-up, with right-hand side and root functions that check every status."""

            def f(self, t, y, ydot, user_data):
                if self.discrete:
                    np.ctypeslib.as_array(_data(ydot), (self.nx,))[:] = 0.0
                    return 0
                return block._rhs(t, _data(y), _data(ydot))

            def g(self, t, y, gout, user_data):
                return block._roots(t, None if self.discrete else _data(y), gout)

        return _Solver(
            nx=self.nx,
            nz=self.nz,
            get_x=lambda x, n: self._check(calls.get_x, "getContinuousStates", x, n),
            set_x=lambda x, n: self._check(calls.set_x, "setContinuousStates", x, n),
            get_dx=None,
            get_z=None,
            get_nominals=lambda x, n: self._check(calls.get_nominals, "getNominalsOfContinuousStates", x, n),
            set_time=None,
            input=None,
            startTime=t0,
            maxStep=self.settings.max_step,
            relativeTolerance=self.settings.relative_tolerance,
            maxNumSteps=100_000,
        )

    def _rhs(self, t: float, x, dx) -> int:
        """CVode's right-hand side: the derivatives at (t, x)."""
        n = ctypes.c_size_t(self.nx)
        return self._in_callback(
            t,
            (self._calls.set_time, "setTime", (ctypes.c_double(t),)),
            (self._calls.set_x, "setContinuousStates", (x, n)),
            (self._calls.get_dx, "getDerivatives", (dx, n)),
        )

    def _roots(self, t: float, x, z) -> int:
        """CVode's root function: the event indicators at (t, x) (x None: a model without states)."""
        steps = [(self._calls.set_time, "setTime", (ctypes.c_double(t),))]
        if x is not None:
            steps.append((self._calls.set_x, "setContinuousStates", (x, ctypes.c_size_t(self.nx))))
        steps.append((self._calls.get_z, "getEventIndicators", (z, ctypes.c_size_t(self.nz))))
        return self._in_callback(t, *steps)

    def _in_callback(self, t: float, *steps) -> int:
        """Run FMU calls inside a CVode callback: 0, or -1 (CVode stops) with the failing call remembered,
        since an exception cannot cross the C solver."""
        for fn, what, args in steps:
            status = fn(self._comp, *args)
            if status > 1:
                self._failure = f"{what} returned status {status} at t={t:.6g} s"
                return -1
        return 0

    def _check(self, fn, what: str, *args, t: float | None = None) -> None:
        """One FMU call outside the solver's callbacks; Discard, Error or Fatal raise."""
        status = fn(self._comp, *args)
        if status > 1:
            when = "" if t is None else f" at t={t:.6g} s"
            raise FmuStatusError(f"FMU {self.name}: {what} returned status {status}{when}", time=t)


def _data(vector):
    """The data pointer of a serial N_Vector (FMPy's NV_DATA_S)."""
    from fmpy.sundials import NV_DATA_S

    return NV_DATA_S(vector)


def _reached(t: float, target: float) -> bool:
    """``t`` is at (or past) ``target`` to round-off of the time's magnitude."""
    return t >= target - 1e-12 * (1.0 + abs(target))


_STOP_TIME = None


def _set_stop_time(cvode_mem, t_stop: float) -> None:
    """CVodeSetStopTime (FMPy binds CVode but not this call): CVode never steps past ``t_stop``."""
    global _STOP_TIME
    if _STOP_TIME is None:
        from fmpy.sundials.libraries import sundials_cvode

        _STOP_TIME = sundials_cvode.CVodeSetStopTime
        _STOP_TIME.argtypes = [ctypes.c_void_p, ctypes.c_double]
        _STOP_TIME.restype = ctypes.c_int
    status = _STOP_TIME(cvode_mem, t_stop)
    if status:
        raise FmuStatusError(f"CVodeSetStopTime({t_stop:.6g}) failed with flag {status}")
