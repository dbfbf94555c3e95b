"""Trim offsets of the schedule on the flight-path angle: the operating point in a climb or descent.

Every design point of :mod:`robustfdi.study.schedule` is trimmed in level flight (the
preset's gamma), and its controller and filter act on deviations from that trim.  In
a steady climb at flight-path angle gamma the same Mach and altitude have another
equilibrium: lift balances W cos(gamma) instead of W, so alpha, the normal
acceleration an (about cos(gamma) g) and the elevator are lower.  Measured from the
level trim, these differences look to the residual generator like a persistent input
its model cannot produce: on the 200-s climb of the transition work (gamma up to 25
deg, no fault) the q residual rose to 14 noise sigmas (threshold 6) while, recomputed
with the trim at the current gamma, it stayed below 0.7 sigma (notes/transit.md).

:func:`climb_trim_table` trims one design point at a grid of flight-path angles
(``CLIMB_ANGLES_DEG``) and keeps the contiguous feasible range around level flight (a
steep descent needs less than idle thrust, a steep climb more than military: those
angles have no trim).  :func:`trim_offsets` interpolates it linearly in gamma, held at
the ends of the feasible range.  The flight computer
(:class:`robustfdi.study.schedule_flight.ScheduledController`) blends these offsets
with the design cell's bilinear weights and takes gamma from the air data,
gamma = asin(h' / VT).
"""

from __future__ import annotations

import math

import numpy as np

from robustfdi.errors import InputError, TrimError

__all__ = ["CLIMB_ANGLES_DEG", "TRIM_OUTPUTS", "climb_trim_table", "flight_path_deg", "operating_point_record",
           "schedule_climb_trims", "trim_offsets"]

#: Flight-path angles (deg) at which each design point is trimmed.
CLIMB_ANGLES_DEG = tuple(float(g) for g in range(-12, 25, 3))
#: The trim values scheduled on gamma: the three outputs the controller and filter see, then the elevator.
TRIM_OUTPUTS = ("y_alpha_deg", "y_q_deg_s", "y_an_g", "elevator_deg")


def operating_point_record(tp) -> dict:
    """A trim point's scheduled values: its state and throttle, and the airframe outputs at trim
    (alpha, q, an) read from a one-sample nonlinear run, as ``sim.closed_loop`` does."""
    from robustfdi.aircraft import simulate

    outputs = np.asarray(simulate(tp, 0.01, dt=0.01).outputs)[0]
    return {"vt": tp.vt, "mach": tp.mach, "altitude_ft": tp.altitude_ft, "elevator_deg": tp.elevator_deg,
            "alpha_deg": float(np.degrees(tp.alpha_rad)), "theta_deg": float(np.degrees(tp.theta_rad)),
            "throttle": tp.throttle, "power": tp.power, "y_alpha_deg": float(outputs[0]),
            "y_q_deg_s": float(outputs[1]), "y_an_g": float(outputs[2])}


def climb_trim_table(mach: float, altitude_ft: float, xcg: float, gammas=CLIMB_ANGLES_DEG,
                     level_gamma_deg: float = 0.0) -> dict:
    """The trim outputs (alpha deg, q deg/s, an g at trim, :func:`operating_point_record`) and the elevator (deg) at each feasible flight-path
    angle of ``gammas`` (deg, increasing), keeping the contiguous run of angles that trim
    around ``level_gamma_deg`` (which must trim).  Returns ``{"gamma_deg": [...], key: [...]}``
    for the keys of ``TRIM_OUTPUTS``."""
    from robustfdi.aircraft import trim

    gammas = sorted(set(float(g) for g in gammas) | {float(level_gamma_deg)})
    rows = {}
    for gamma in gammas:
        try:
            tp = trim(mach=mach, altitude_ft=altitude_ft, xcg=xcg, gamma_deg=gamma)
        except TrimError:
            rows[gamma] = None
            continue
        record = operating_point_record(tp)
        rows[gamma] = tuple(record[key] for key in TRIM_OUTPUTS)
    level = gammas.index(float(level_gamma_deg))
    if rows[gammas[level]] is None:
        raise TrimError(f"Mach {mach:g}, {altitude_ft:g} ft does not trim at the level gamma {level_gamma_deg:g} deg")
    low, high = level, level
    while low > 0 and rows[gammas[low - 1]] is not None:
        low -= 1
    while high < len(gammas) - 1 and rows[gammas[high + 1]] is not None:
        high += 1
    kept = gammas[low:high + 1]
    table = {"gamma_deg": kept}
    for i, key in enumerate(TRIM_OUTPUTS):
        table[key] = [rows[g][i] for g in kept]
    return table


def trim_offsets(table: dict, gamma_deg: float) -> np.ndarray:
    """``TRIM_OUTPUTS`` at ``gamma_deg``, linear in gamma between the table's angles and
    held at its ends (outside the feasible range the nearest trim is the best available)."""
    grid = table["gamma_deg"]
    if len(grid) == 1:
        return np.array([table[key][0] for key in TRIM_OUTPUTS])
    return np.array([np.interp(gamma_deg, grid, table[key]) for key in TRIM_OUTPUTS])


def flight_path_deg(mach: float, altitude_ft: float, climb_rate_ft_s: float) -> float:
    """gamma = asin(h' / VT) in degrees, VT = Mach x the speed of sound at the altitude."""
    from robustfdi.aircraft import atmosphere

    vt = mach * atmosphere.speed_of_sound(altitude_ft)
    if not vt > 0:
        raise InputError(f"air data give no airspeed (Mach {mach}, {altitude_ft} ft)")
    return math.degrees(math.asin(min(max(climb_rate_ft_s / vt, -1.0), 1.0)))


def schedule_climb_trims(schedule, gammas=CLIMB_ANGLES_DEG) -> dict:
    """{(mach, altitude_ft): climb-trim table} of every design point of ``schedule``: the
    stored ``climb_trim`` of each point record, or (schedules written before it was
    stored) :func:`climb_trim_table` computed now at the schedule's c.g. and level gamma."""
    tables = {}
    for mach in schedule.machs:
        for altitude in schedule.altitudes_ft:
            record = schedule.point(mach, altitude)
            tables[(mach, altitude)] = record.get("climb_trim") or climb_trim_table(
                mach, altitude, schedule.data["xcg"], gammas, level_gamma_deg=schedule.data["gamma_deg"])
    return tables
