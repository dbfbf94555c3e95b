"""Simulation scenarios of the pitch-axis study (paper section 5, Figs. 5-7).

A scenario is a record of exogenous signals on a uniform time grid:

* the pilot's pitch-rate command ``r`` (deg/s), a doublet;
* the elevator (actuator) fault, in deg, added at the actuator output;
* the pitch-rate sensor fault, in deg/s, added to the q measurement;
* optional sensor noise on the alpha, q and an measurements.

The paper fixes the fault profiles (1 deg elevator step at 20 s, 0.2 deg/s q-sensor
doublet between 10 s and 25 s) and the command amplitude (1 deg/s doublet) but gives no
timing for the command.  Our default, :data:`PAPER_COMMAND_TIMES` (the preset's
``[scenario] command_start_s = 1``, ``command_half_period_s = 2``), is +1 deg/s from 1 s
to 3 s and -1 deg/s from 3 s to 5 s: each half lasts as long as the 2 s settling time
the paper reports, so a settling time above 2 s shows as an unsettled edge.  The q-sensor
doublet switches sign halfway through its interval (17.5 s).

Deterministic signals are piecewise constant (right-continuous), with their switching
times on the simulation grid so that a zero-order-hold discretization is exact.  Sensor
noise is band limited: independent Gaussian samples of standard deviation W_n (eqs.
47-49, W_n static) every ``sample_time`` seconds, linearly interpolated in between, so
that it is continuous (an ODE solver integrates it without stalling on jumps) and a
first-order-hold discretization is exact.
"""

from __future__ import annotations

from bisect import bisect_right
from dataclasses import dataclass, field

import numpy as np

from robustfdi.errors import InputError

#: Command doublet of the default study: (t_on, t_switch, t_off) in s.
PAPER_COMMAND_TIMES = (1.0, 3.0, 5.0)
#: Pitch-rate command amplitude, deg/s (section 5: "1 deg/sec doublet command").
PAPER_COMMAND_AMPLITUDE = 1.0
#: Elevator fault: 1 deg step at 20 s (section 5).
PAPER_ELEVATOR_FAULT = (1.0, 20.0)
#: q-sensor fault: 0.2 deg/s doublet between 10 s and 25 s; we switch sign at 17.5 s.
PAPER_Q_FAULT = (0.2, (10.0, 17.5, 25.0))
#: Sensor noise standard deviations (alpha deg, q deg/s, an g), eqs. 47-49.
PAPER_NOISE_STD = (0.1, 0.1, 0.01)


@dataclass(frozen=True)
class PiecewiseConstant:
    """f(t) = levels[k] for times[k] <= t < times[k+1], 0 before times[0] (right-continuous)."""

    times: tuple[float, ...] = ()
    levels: tuple[float, ...] = ()

    def __post_init__(self):
        times = tuple(float(t) for t in self.times)
        levels = tuple(float(v) for v in self.levels)
        if len(times) != len(levels):
            raise InputError(
                f"piecewise-constant signal: {len(times)} switching times but {len(levels)} levels")
        if not all(np.isfinite(times)) or not all(np.isfinite(levels)):
            raise InputError(f"piecewise-constant signal has a non-finite time or level: {times}, {levels}")
        if any(b <= a for a, b in zip(times, times[1:])):
            raise InputError(f"switching times must increase strictly, got {times}")
        object.__setattr__(self, "times", times)
        object.__setattr__(self, "levels", levels)

    def __call__(self, t):
        """The signal at time(s) ``t`` (scalar or array)."""
        if isinstance(t, float):
            # the ODE right-hand side asks for one instant per call: bisect_right is
            # searchsorted(side="right") without numpy's per-call overhead
            index = bisect_right(self.times, t) - 1
            return self.levels[index] if index >= 0 else 0.0
        t_arr = np.asarray(t, dtype=float)
        if not self.times:
            return np.zeros_like(t_arr) if t_arr.ndim else 0.0
        index = np.searchsorted(np.asarray(self.times), t_arr, side="right") - 1
        values = np.where(index >= 0, np.asarray(self.levels)[np.maximum(index, 0)], 0.0)
        return values if t_arr.ndim else float(values)

    @property
    def amplitude(self) -> float:
        """Largest |level| (0 for the zero signal)."""
        return max((abs(v) for v in self.levels), default=0.0)

    def to_dict(self) -> dict:
        return {"times": list(self.times), "levels": list(self.levels)}


def step(amplitude: float, t_on: float) -> PiecewiseConstant:
    """A step of ``amplitude`` from ``t_on`` on."""
    return PiecewiseConstant((t_on,), (amplitude,))


def doublet(amplitude: float, t_on: float, t_switch: float, t_off: float) -> PiecewiseConstant:
    """+amplitude on [t_on, t_switch), -amplitude on [t_switch, t_off), 0 elsewhere."""
    return PiecewiseConstant((t_on, t_switch, t_off), (amplitude, -amplitude, 0.0))


def zero_signal() -> PiecewiseConstant:
    return PiecewiseConstant()


@dataclass(frozen=True)
class NoiseRealization:
    """One seeded noise history: ``samples[k]`` at ``sample_times[k]``, linear in between."""

    sample_times: np.ndarray
    samples: np.ndarray  # (n_samples, n_channels)

    def __call__(self, t):
        """Noise at time(s) ``t``: shape (n_channels,) for a scalar, (nt, n_channels) for an array."""
        t_arr = np.atleast_1d(np.asarray(t, dtype=float))
        values = np.column_stack([np.interp(t_arr, self.sample_times, channel) for channel in self.samples.T])
        return values[0] if np.ndim(t) == 0 else values


@dataclass(frozen=True)
class SensorNoise:
    """Band-limited Gaussian sensor noise with per-channel standard deviations ``std``.

    ``std`` are the static noise weights W_n (eqs. 47-49) in the measurement's units;
    samples are drawn every ``sample_time`` s from ``numpy.random.default_rng(seed)``.
    """

    std: tuple[float, ...] = PAPER_NOISE_STD
    sample_time: float = 0.01
    seed: int = 0

    def __post_init__(self):
        std = tuple(float(s) for s in self.std)
        if any(not np.isfinite(s) or s < 0 for s in std):
            raise InputError(f"noise standard deviations must be finite and >= 0, got {std}")
        if not (np.isfinite(self.sample_time) and self.sample_time > 0):
            raise InputError(f"noise sample_time must be > 0, got {self.sample_time}")
        object.__setattr__(self, "std", std)

    def realize(self, t_final: float) -> NoiseRealization:
        n_samples = int(np.ceil(t_final / self.sample_time - 1e-9)) + 1
        sample_times = np.arange(n_samples) * self.sample_time
        rng = np.random.default_rng(self.seed)
        samples = rng.standard_normal((n_samples, len(self.std))) * np.asarray(self.std)
        return NoiseRealization(sample_times, samples)

    def to_dict(self) -> dict:
        return {"std": list(self.std), "sample_time": self.sample_time, "seed": self.seed}


@dataclass(frozen=True)
class Scenario:
    """Exogenous signals of one closed-loop run on the grid 0, dt, ..., t_final.

    ``grid_tol`` (default 1e-9, relative to dt) is how far a switching time may sit from
    a grid point; ZOH simulation is exact only for switching times on the grid.
    """

    name: str
    t_final: float
    dt: float
    command: PiecewiseConstant = field(default_factory=zero_signal)
    elevator_fault: PiecewiseConstant = field(default_factory=zero_signal)
    q_sensor_fault: PiecewiseConstant = field(default_factory=zero_signal)
    noise: SensorNoise | None = None
    grid_tol: float = 1e-9

    def __post_init__(self):
        if not (np.isfinite(self.dt) and self.dt > 0):
            raise InputError(f"scenario {self.name!r}: dt must be > 0, got {self.dt}")
        if not (np.isfinite(self.t_final) and self.t_final >= self.dt):
            raise InputError(f"scenario {self.name!r}: t_final must be >= dt = {self.dt}, got {self.t_final}")
        steps = self.t_final / self.dt
        if abs(steps - round(steps)) > self.grid_tol * max(1.0, steps):
            raise InputError(f"scenario {self.name!r}: t_final = {self.t_final} is not a multiple of dt = {self.dt}")
        for label, signal in (("command", self.command), ("elevator_fault", self.elevator_fault),
                              ("q_sensor_fault", self.q_sensor_fault)):
            for t_switch in signal.times:
                k = t_switch / self.dt
                if abs(k - round(k)) > self.grid_tol * max(1.0, abs(k)):
                    raise InputError(
                        f"scenario {self.name!r}: {label} switches at t = {t_switch} s, "
                        f"which is not on the dt = {self.dt} s grid")

    @property
    def time(self) -> np.ndarray:
        return np.arange(int(round(self.t_final / self.dt)) + 1) * self.dt

    def deterministic_inputs(self, t: np.ndarray | None = None) -> np.ndarray:
        """Columns r, f_elevator, f_q at the grid times (nt, 3)."""
        t = self.time if t is None else t
        return np.column_stack([self.command(t), self.elevator_fault(t), self.q_sensor_fault(t)])

    def noise_inputs(self, t: np.ndarray | None = None) -> np.ndarray:
        """Columns n_alpha, n_q, n_an at the grid times (nt, 3); zeros without noise."""
        t = self.time if t is None else t
        if self.noise is None:
            return np.zeros((len(t), 3))
        return self.noise.realize(self.t_final)(t)

    def to_dict(self) -> dict:
        return {
            "name": self.name, "t_final": self.t_final, "dt": self.dt,
            "command_deg_s": self.command.to_dict(),
            "elevator_fault_deg": self.elevator_fault.to_dict(),
            "q_sensor_fault_deg_s": self.q_sensor_fault.to_dict(),
            "noise": None if self.noise is None else self.noise.to_dict(),
        }


def paper_scenarios(*, t_final: float = 40.0, dt: float = 0.01,
                    command_amplitude: float = PAPER_COMMAND_AMPLITUDE,
                    command_times: tuple[float, float, float] = PAPER_COMMAND_TIMES,
                    elevator_fault: tuple[float, float] = PAPER_ELEVATOR_FAULT,
                    q_fault: tuple[float, tuple[float, float, float]] = PAPER_Q_FAULT,
                    noise_std: tuple[float, ...] = PAPER_NOISE_STD,
                    noise_sample_time: float = 0.01, noise_seed: int = 0) -> dict[str, Scenario]:
    """The study's three runs (section 5), keyed by name.

    * ``doublet``: the pitch-rate command doublet alone (Figs. 5-6; settling time, elevator);
    * ``faults``: doublet plus both faults, noise free (Fig. 7; exact fault estimation);
    * ``faults_noise``: the same with seeded sensor noise (Fig. 7 under noise).
    """
    command = doublet(command_amplitude, *command_times)
    el_fault = step(*elevator_fault)
    q_amplitude, q_times = q_fault
    q_sensor = doublet(q_amplitude, *q_times)
    noise = SensorNoise(noise_std, noise_sample_time, noise_seed)
    return {
        "doublet": Scenario("doublet", t_final, dt, command),
        "faults": Scenario("faults", t_final, dt, command, el_fault, q_sensor),
        "faults_noise": Scenario("faults_noise", t_final, dt, command, el_fault, q_sensor, noise),
    }


def scenarios_from_preset(section: dict, noise_std: tuple[float, ...] = PAPER_NOISE_STD) -> dict[str, Scenario]:
    """:func:`paper_scenarios` from a validated ``[scenario]`` preset section.

    ``noise_std``: the static noise weights W_n (alpha deg, q deg/s, an g).  The noise
    samples every ``dt`` (band limit 1/(2 dt)); ``noise = false`` drops the noisy run.
    """
    start, half = section["command_start_s"], section["command_half_period_s"]
    q_start, q_end = section["sensor_fault_start_s"], section["sensor_fault_end_s"]
    if q_end <= q_start:
        raise InputError(f"[scenario] sensor_fault_end_s = {q_end} must exceed sensor_fault_start_s = {q_start}")
    runs = paper_scenarios(
        t_final=section["t_final"], dt=section["dt"],
        command_amplitude=section["command_amplitude_deg_s"],
        command_times=(start, start + half, start + 2 * half),
        elevator_fault=(section["elevator_fault_deg"], section["elevator_fault_time_s"]),
        q_fault=(section["sensor_fault_deg_s"], (q_start, 0.5 * (q_start + q_end), q_end)),
        noise_std=noise_std, noise_sample_time=section["dt"], noise_seed=section["seed"])
    if not section["noise"]:
        del runs["faults_noise"]
    return runs
