"""The scenario stage's nonlinear F-16 runs, flown by the background worker ahead of time.

The study's ``nonlinear_vs_linear`` check and its diagnosis (:mod:`robustfdi.study.nonlinear_deviation`)
fly the loop on the nonlinear F-16 twice, the noise-free fault scenario at full amplitude and
at the diagnosis's amplitude scale, about 1.3 s CPU each.  Both depend only on the loop
(plant, D-K controller, detection filter), the scenario and the trim, all known once the
filter is designed.  :class:`NonlinearRuns` hands them to the study's background worker
(:class:`robustfdi.study.background.Background`) at that point, ahead of the figures queued
there, so they fly while this process reduces the controller and runs the linear scenarios.

The worker runs the same function on the same numbers: ``control.StateSpace`` does not
pickle, so the loop travels as its matrices and signal names (:func:`portable_loop`) and is
rebuilt there (:func:`restore_loop`), exactly.  A run the worker has not started when it is
asked for is flown in the caller (``Pending.result``), and while the worker flies one the
caller is waiting for, the caller draws the figures queued behind it; if the worker has died,
the run is flown in the caller; without a worker every run is flown in the caller when first
asked for.
"""

from __future__ import annotations

import control as ct
import numpy as np

from robustfdi.errors import BackgroundWorkerError
from robustfdi.sim.closed_loop import LoopComponents, simulate_nonlinear

_SYSTEMS = ("airframe", "actuator", "controller", "residual_generator", "pilot")


def portable_system(sys: ct.StateSpace | None) -> dict | None:
    """``sys`` as picklable data (A, B, C, D, signal names, dt), or None for None."""
    if sys is None:
        return None
    return {"matrices": tuple(np.array(m, dtype=float) for m in (sys.A, sys.B, sys.C, sys.D)),
            "inputs": list(sys.input_labels), "outputs": list(sys.output_labels),
            "states": list(sys.state_labels), "dt": sys.dt}


def restored_system(data: dict | None) -> ct.StateSpace | None:
    """The ``control.StateSpace`` that :func:`portable_system` described (same matrices and names)."""
    if data is None:
        return None
    return ct.ss(*data["matrices"], data["dt"], inputs=data["inputs"], outputs=data["outputs"],
                 states=data["states"])


def portable_loop(components: LoopComponents) -> dict:
    """``components`` as picklable data: each system's A, B, C, D, signal names and dt."""
    data = {name: portable_system(getattr(components, name)) for name in _SYSTEMS}
    data["sensors"] = tuple(portable_system(sensor) for sensor in components.sensors)
    data["residual_names"] = tuple(components.residual_names)
    return data


def restore_loop(data: dict) -> LoopComponents:
    """The :class:`LoopComponents` that :func:`portable_loop` described (same matrices and names)."""
    return LoopComponents(sensors=tuple(restored_system(sensor) for sensor in data["sensors"]),
                          residual_names=data["residual_names"],
                          **{name: restored_system(data[name]) for name in _SYSTEMS})


def fly_nonlinear(loop: dict, scenario, trim_point):
    """``sim.simulate_nonlinear`` of the loop :func:`portable_loop` described, altitude held
    (the background worker's task)."""
    return simulate_nonlinear(restore_loop(loop), scenario, trim_point, hold_altitude=True)


class NonlinearRuns:
    """The nonlinear runs (altitude held, as the study's check flies them) of one loop, by
    scenario name: ``scenarios`` maps names to ``sim.Scenario``.  With ``background`` (a
    :class:`robustfdi.study.background.Background`) every run is submitted at once, ahead
    of the tasks queued there, in the order of ``scenarios``; else each is flown here when
    first asked for (:meth:`run`)."""

    def __init__(self, components: LoopComponents, trim_point, scenarios: dict, background=None):
        self._components, self._trim_point, self._scenarios = components, trim_point, dict(scenarios)
        self._pending = {}
        if background is None:
            return
        loop = portable_loop(components)
        try:
            for name in reversed(self._scenarios):  # each goes ahead of those submitted before it
                self._pending[name] = background.submit_first(fly_nonlinear, loop, self._scenarios[name], trim_point)
        except BackgroundWorkerError:  # the worker takes no more tasks: fly them here
            self.discard()

    @property
    def controller(self) -> ct.StateSpace:
        """The controller the runs fly."""
        return self._components.controller

    def run(self, name: str):
        """The run of scenario ``name`` (a ``sim.Run`` with its ``simulation``)."""
        pending = self._pending.pop(name, None)
        if pending is not None:
            try:
                return pending.result(help_out=True)  # the caller draws queued figures meanwhile
            except BackgroundWorkerError:  # the worker died (not the run's own error): fly it here
                pass
        return simulate_nonlinear(self._components, self._scenarios[name], self._trim_point, hold_altitude=True)

    def getter(self, name: str):
        """A function returning :meth:`run` ``(name)``."""
        return lambda: self.run(name)

    def discard(self) -> None:
        """The runs not asked for yet are not wanted (the worker drops or abandons them)."""
        for pending in self._pending.values():
            pending.discard()
        self._pending.clear()
