"""Figures and files of the scheduled transitions (:mod:`robustfdi.study.schedule_flight`).

:func:`write_flights` flies the manoeuvres with a schedule folder's design and writes
``flight_<name>.png`` (tracking; elevator and its rate against the actuator limits;
Mach/altitude path over the design grid; post-filtered residuals with their scheduled
thresholds and the alarms; the scheduled CUSUM), ``flights.json`` (every flight's summary)
and ``flights.md`` (the report section, :func:`flights_report`) into it::

    python -m robustfdi.study.schedule_flight_figures DIR      # the two default transitions
    robustfdi schedule --out DIR ... --flights                 # the same after the design
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

from robustfdi.study.report import write_json

__all__ = ["flight_line", "flights_report", "plot_flight", "write_flights"]


def flight_line(name: str, summary: dict) -> str:
    """One line of a flight's summary: path, limits, alarms, detection and isolation."""
    def outcomes(faults):
        return ", ".join(f"{f}: {'detected' if v['detected'] else 'MISSED'}"
                         + (f" after {v['delay_s']:.2f} s, isolated as {v['isolated_as']}" if v["detected"] else "")
                         for f, v in faults.items())

    faults = outcomes(summary["faults"])
    margin = "/".join(f"{v:.2f}" for v in summary["max_fault_free_ratio"] or ())
    sequential = summary.get("sequential")
    cusum = "" if sequential is None else (
        f"; CUSUM: false alarms {sequential['false_alarms']}, fault-free peak g/h "
        + "/".join(f"{v:.2f}" for v in sequential["max_fault_free_ratio"] or ()) + f", {outcomes(sequential['faults'])}")
    return (f"{name}: Mach {summary['mach_range'][0]:.3f}-{summary['mach_range'][1]:.3f}, "
            f"{summary['altitude_range_ft'][0]:.0f}-{summary['altitude_range_ft'][1]:.0f} ft, "
            f"{summary['cells_visited']} cells; |elevator| max {summary['max_abs_elevator_deg']:.2f} deg, "
            f"rate {summary['max_abs_elevator_rate_deg_s']:.1f} deg/s; q tracking rms "
            f"{summary['q_tracking_rms_deg_s']:.3f} deg/s; sigma thresholds: false alarms {summary['false_alarms']}, "
            f"fault-free peak |z|/h {margin}, {faults}{cusum}")


def _outcome(fault: dict) -> str:
    if not fault["detected"]:
        return "missed"
    return f"{fault['delay_s']:.2f} s, {'isolated' if fault['isolated'] else 'isolated as ' + fault['isolated_as']}"


def flights_report(summaries: dict) -> str:
    """The report section (markdown) of the flights: one column per flight, the path, the
    limits, tracking, and per decision logic the false alarms, the fault-free margin
    (peak statistic / threshold) and each fault's detection delay and isolation."""
    names = list(summaries)
    rows = [("start → end", lambda s: f"Mach {s['manoeuvre']['mach']:.3f}, {s['manoeuvre']['altitude_ft']:.0f} ft → "
                                      f"Mach {s['final']['mach']:.3f}, {s['final']['altitude_ft']:.0f} ft"),
            ("design cells visited", lambda s: str(s["cells_visited"])),
            ("flight path (deg); throttle", lambda s: "{:.1f} … {:.1f}; {:.2f} … {:.2f}".format(
                *s["flight_path_range_deg"], *s["throttle_range"])),
            ("max \\|elevator\\| / max \\|rate\\| (limits 25 deg, 60 deg/s)",
             lambda s: f"{s['max_abs_elevator_deg']:.2f} deg / {s['max_abs_elevator_rate_deg_s']:.1f} deg/s"),
            ("q − T_id r: rms / max (deg/s)", lambda s: f"{s['q_tracking_rms_deg_s']:.3f} / {s['q_tracking_max_deg_s']:.2f}"),
            ("σ-threshold: false alarms; fault-free peak \\|z\\|/h", lambda s: f"{s['false_alarms']}; " + " / ".join(
                f"{v:.2f}" for v in s["max_fault_free_ratio"] or ()))]
    rows += [(f"σ-threshold: {f}", lambda s, f=f: _outcome(s["faults"][f])) for f in summaries[names[0]]["faults"]]
    if all(summaries[n].get("sequential") for n in names):
        rows += [("CUSUM (0.01/h): false alarms; fault-free peak g/h", lambda s: f"{s['sequential']['false_alarms']}; "
                  + " / ".join(f"{v:.2f}" for v in s["sequential"]["max_fault_free_ratio"] or ()))]
        rows += [(f"CUSUM: {f}", lambda s, f=f: _outcome(s["sequential"]["faults"][f]))
                 for f in summaries[names[0]]["faults"]]
    lines = ["## Transition flights on the nonlinear F-16", "",
             f"Seed {summaries[names[0]]['seed']}, sensor noise {'on' if summaries[names[0]]['noise'] else 'off'}; "
             "figures `flight_<name>.png`, numbers `flights.json`.", "",
             "| | " + " | ".join(names) + " |", "|---|" + "---|" * len(names)]
    lines += ["| " + label + " | " + " | ".join(cell(summaries[n]) for n in names) + " |" for label, cell in rows]
    return "\n".join(lines) + "\n"


def plot_flight(record, path, schedule=None) -> Path:
    """Write the four-panel figure of one :class:`FlightRecord` to ``path``."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    s = {k: np.asarray(v) for k, v in record.signals.items() if k != "residual_names"}
    t = s["t"]
    panels = 5 if "cusum_ratio" in s else 4
    fig, axes = plt.subplots(panels, 1, figsize=(9, 3 * panels))
    ax = axes[0]
    ax.plot(t, s["q_command_deg_s"], "k:", label="q command")
    ax.plot(t, s["q_ideal_deg_s"], "k--", label="ideal model T_id")
    ax.plot(t, s["q_deg_s"], label="q")
    ax.set_ylabel("deg/s")
    ax.set_title(f"{record.manoeuvre['name']}: pitch-rate tracking")
    ax.legend(fontsize=8)
    ax = axes[1]
    ax.plot(t, s["elevator_deg"], label="elevator (deg)")
    ax.plot(t, s["elevator_rate_deg_s"], alpha=0.6, label="elevator rate (deg/s)")
    for limit, style in ((25.0, "r--"), (60.0, "m:")):
        ax.axhline(limit, color=style[0], ls=style[1:]), ax.axhline(-limit, color=style[0], ls=style[1:])
    ax.set_ylim(-65, 65)
    ax.legend(fontsize=8)
    ax.set_title("elevator and rate vs limits (25 deg, 60 deg/s)")
    ax = axes[2]
    ax.plot(s["mach"], s["altitude_ft"])
    if schedule is not None:
        grid = [(m, h) for m in schedule.machs for h in schedule.altitudes_ft]
        ax.plot(*zip(*grid), "k.", label="design points")
        for m in schedule.machs:
            ax.axvline(m, color="0.85", lw=0.8)
        for h in schedule.altitudes_ft:
            ax.axhline(h, color="0.85", lw=0.8)
    ax.set_xlabel("Mach")
    ax.set_ylabel("altitude (ft)")
    ax.set_title("flight path over the design grid")
    ax = axes[3]
    for i, name in enumerate(record.signals["residual_names"]):
        line, = ax.plot(t, s["post_filtered"][i] / s["thresholds"][i], label=f"{name}: z/h")
        alarm = s["alarms"][i].astype(bool)
        ax.plot(t[alarm], np.full(alarm.sum(), 1.2 + 0.2 * i), "|", color=line.get_color())
    ax.axhline(1, color="r", ls="--"), ax.axhline(-1, color="r", ls="--")
    for name, w in record.summary["faults"].items():
        ax.axvspan(w["t_on"], w["t_off"], alpha=0.12, color="C0" if name == "elevator" else "C1")
    ax.set_xlabel("t (s)")
    ax.set_title("post-filtered residuals / scheduled thresholds (bars: alarms; shaded: faults)")
    ax.legend(fontsize=8)
    if panels == 5:
        ax = axes[4]
        for i, name in enumerate(record.signals["residual_names"]):
            ax.plot(t, s["cusum_ratio"][i], label=f"{name}: g/h")
        ax.axhline(1, color="r", ls="--")
        for name, w in record.summary["faults"].items():
            ax.axvspan(w["t_on"], w["t_off"], alpha=0.12, color="C0" if name == "elevator" else "C1")
        ax.set_yscale("symlog", linthresh=1.0)
        ax.set_xlabel("t (s)")
        ax.set_title("scheduled CUSUM g / h(p) (restarts after each alarm; 0.01 false alarms per hour)")
        ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)
    return Path(path)


def write_flights(schedule_dir, manoeuvres=None, *, seed: int = 0, progress=print, sequential: bool = True,
                  **options) -> dict:
    """Fly ``manoeuvres`` (default: accelerating climb and descending deceleration) with the
    schedule in ``schedule_dir``; write the figures and ``flights.json`` there; return the summaries.
    With ``sequential`` the scheduled CUSUM (:mod:`robustfdi.study.schedule_decision`) is
    calibrated at every design point first and decides on every flight too."""
    from robustfdi.study.schedule import load_schedule
    from robustfdi.study.schedule_decision import calibrate_schedule
    from robustfdi.study.schedule_flight import accelerating_climb, descending_deceleration, fly_transition

    folder = Path(schedule_dir)
    schedule = load_schedule(folder)
    manoeuvres = manoeuvres or (accelerating_climb(), descending_deceleration())
    if sequential and "cusum_calibration" not in options:
        options["cusum_calibration"] = calibrate_schedule(schedule, time_constant=options.get("time_constant", 1.0),
                                                          sample_time=options.get("dt", 0.02))
    summaries = {}
    for manoeuvre in manoeuvres:
        record = fly_transition(schedule, manoeuvre, seed=seed, **options)
        plot_flight(record, folder / f"flight_{manoeuvre.name}.png", schedule)
        summaries[manoeuvre.name] = {"manoeuvre": record.manoeuvre, **record.summary}
        write_json(folder / "flights.json", summaries)
        (folder / "flights.md").write_text(flights_report(summaries), encoding="utf-8")
        if progress is not None:
            progress(flight_line(manoeuvre.name, record.summary))
    return summaries


if __name__ == "__main__":
    write_flights(sys.argv[1])
