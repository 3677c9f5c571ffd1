"""``swingboard-report``: the session report of a recorded bag, or the course page of many.

    swingboard-report BAG [--out DIR] [--json]      one session: <bag>/report/
    swingboard-report --course DIR [--out DIR2]     a patient's course: every bag under DIR
    swingboard-report --schema [session|course]     print the JSON Schema of summary.json / course.json

The session report writes ``summary.txt``, ``summary.json`` (schema:
:mod:`swingboard_recorder.summary_schema`), the PNG plots and ``index.html`` (self-contained: the
plots are embedded) into ``--out`` (default ``<bag>/report``), and prints the summary text (or,
with ``--json``, the summary as JSON) on stdout. Damaged bags are reported as far as they can be
read, with every problem listed; a bag with nothing readable is one error line on stderr and exit
code 2. The course page: :mod:`swingboard_recorder.course`.
"""
from __future__ import annotations

import argparse
import json
import math
import pathlib
import sys

import numpy as np

from . import event_groups
from .bag_reader import Bag, BagReadError
from .report_html import session_page
from .session_analysis import (LEVEL_NAMES, PHASE_HOLD_EXTENSION, PHASE_HOLD_FLEXION, Session, extract,
                               summarize)
from .session_sheet import format_duration

MAX_PLOT_POINTS = 20000
PLOTS = ("board_angle.png", "board_point.png", "torque.png", "events.png")
CAPTIONS = {
    "board_angle.png": "Board angle: measured and the generator's reference; cycles numbered, holds shaded; "
                       "red/orange lines: safety STOP/WARN (grey dotted: before the session, during the bring-up).",
    "board_point.png": "Board point E: speed and acceleration against their limits.",
    "torque.png": "Torque at the crank: the command, its feed-forward and feedback parts, the model terms.",
    "events.png": "Safety level and every event on the time axis (labels thinned; the full list is above).",
}
SESSION_MARGIN = 3.0   # s shown before the session start and after its end


def _fmt(value, digits: int = 3) -> str:
    if value is None or (isinstance(value, float) and not math.isfinite(value)):
        return "-"
    return f"{value:.{digits}g}" if abs(value) < 1e4 else f"{value:.0f}"


def _n(value, digits: int = 1) -> str:
    return "-" if value is None else f"{value:.{digits}f}"


def format_summary(summary: dict) -> str:
    """The therapist/engineer-readable text of a :func:`summarize` result (what summary.txt holds)."""
    o, p, a = summary["outcome"], summary["prescription"], summary["achieved"]
    lines = [f"swingboard session report: {summary['session'] or '(no session record)'}"
             + (f"  course {summary['course_id']}" if summary["course_id"] else ""),
             f"recorded {summary['started'] or 'unknown'}, profile {summary['profile'] or 'unknown'}, "
             f"session {format_duration(summary['duration'])}",
             "", f"OUTCOME: {o['line']}", ""]
    lines.append(f"range (deg)      setting  largest given  achieved")
    lines.append(f"  flexion        {_n(p.get('flexion_deg')):>7}  {_n(a['prescribed_flexion_deg']):>13}  "
                 f"{_n(a['flexion_deg']):>8}")
    lines.append(f"  extension      {_n(p.get('extension_deg')):>7}  {_n(a['prescribed_extension_deg']):>13}  "
                 f"{_n(a['extension_deg']):>8}")
    lines.append(f"speed {_n(p.get('board_speed_deg_s'))} deg/s set, {_n(a['speed_deg_s'])} reached; holds "
                 f"{_n(p.get('hold_flexion'))}/{_n(p.get('hold_extension'))} s set, "
                 f"{_n(a['hold_flexion'])}/{_n(a['hold_extension'])} s held (flexion/extension)")
    lines.append(f"\ncycles: {len(summary['cycles'])} started, {o['cycles_completed']} completed"
                 + (f" of {o['cycles_prescribed']}" if o["cycles_prescribed"] else ""))
    if summary["cycles"]:
        lines.append("  cycle  time (s)         flexion given/reached  extension given/reached  "
                     "speed given/reached  holds  done")
    for row in summary["cycles"]:
        lines.append(f"  {row['cycle']:5d}  {row['start']:7.1f}-{row['end']:7.1f}  "
                     f"{_n(row['prescribed_flexion_deg']):>10}/{_n(row.get('flexion_deg')):<10}  "
                     f"{_n(row['prescribed_extension_deg']):>12}/{_n(row.get('extension_deg')):<11}  "
                     f"{_n(row['prescribed_speed_deg_s']):>9}/{_n(row.get('speed_deg_s')):<9}  "
                     f"{row['hold_flexion']:.1f}/{row['hold_extension']:.1f}  {'yes' if row['completed'] else 'no'}")
    load = summary["load"]
    lines.append("\npatient load: " + (f"{load['mass']:.2f} kg (+/- {_fmt(load['mass_stddev'])}) at "
                                       f"{_fmt(load['com_distance'])} m" if load else "no estimate recorded"))
    r = summary["resistance"]
    if r["peak_interaction_torque"] is not None:
        lines.append(f"largest interaction torque {r['peak_interaction_torque']:.2f} N*m at {r['at']:.1f} s "
                     f"(cycle {r['cycle']})")
    lines.append(f"load reversals: {r['count']}")
    lines.extend(f"  {x['time']:8.1f} s  cycle {x['cycle']}: {x['reason']}" for x in r["reversals"])

    groups = summary["event_groups"]
    totals = event_groups.counts(groups)
    lines.append(f"\nevents: {len(summary['events'])} ({totals['safety']} safety, {totals['warning']} warnings), "
                 f"grouped (times in s from the session start):")
    for g in groups:
        when = f"{g['first']:8.1f}" + (f"..{g['last']:.1f}" if g["count"] > 1 else "")
        lines.append(f"  {g['severity']:7s} {when:>16} s  {g['count']:4d}x  {g['node'] or g['source']}: {g['text']}")

    lines.append("\n--- engineer's section ---")
    units = {"speed": "m/s", "acceleration": "m/s^2", "jerk": "m/s^3"}
    if "board_point" in summary:
        lines.append("board point E (peak, limit, time over limit):")
        for key, row in summary["board_point"].items():
            source = summary["limits"][key]["source"]
            lines.append(f"  {key:12s} {_fmt(row['peak'])} {units[key]} at {row['at']:.2f} s, "
                         f"limit {_fmt(row['limit'])} ({source}), over limit {row['time_over_limit']:.3f} s")
    if "board_angle_deg" in summary:
        lines.append(f"board angle range (whole recording): {summary['board_angle_deg']['min']:+.1f} .. "
                     f"{summary['board_angle_deg']['max']:+.1f} deg")
    if "tracking" in summary:
        lines.append(f"tracking error while torque was given ({summary['tracking']['samples']} samples):")
        for key in ("board_angle_error_deg", "crank_angle_error_deg"):
            row = summary["tracking"][key]
            lines.append(f"  {key[:-4]:18s} rms {row['rms']:.3f} deg, p95 {row['p95']:.3f} deg, "
                         f"max {row['max']:.3f} deg")
    if "torque_command" in summary:
        lines.append("torque at the crank (rms / p95 / max of |value|, N*m):")
        for name, row in summary["torque_command"].items():
            if isinstance(row, dict):
                lines.append(f"  {name:20s} {row['rms']:.3f} / {row['p95']:.3f} / {row['max']:.3f}")
        lines.append(f"  saturated {100 * summary['torque_command']['saturated_fraction']:.1f} % of commands")
    for name, row in summary.get("torque_parts", {}).items():
        if row["max"] > 0:
            lines.append(f"  {name:20s} {row['rms']:.3f} / {row['p95']:.3f} / {row['max']:.3f}")
    if "energy" in summary:
        lines.append("mechanical work at the crank (torque x crank velocity), J:")
        for name, row in summary["energy"].items():
            lines.append(f"  {name:10s} given {row['positive']:.2f}, taken back {row['negative']:.2f}, "
                         f"net {row['net']:.2f}")
    timing = [t for t in summary["timing"] if t["timing"]]
    if timing:
        lines.append("timing health (/diagnostics):")
        for t in timing:
            lines.append(f"  {t['name']}: worst {t['worst_level']}, not OK {100 * t['not_ok_fraction']:.0f} %, "
                         f"last: {t['last_message']}")
    lines.append("messages: " + ", ".join(f"{t} {n}" for t, n in summary["topic_counts"].items()))
    if summary["problems"]:
        lines.append("\nproblems with the bag:")
        lines.extend(f"  {p}" for p in summary["problems"])
    lines.append("\nfull event list: summary.json (events) and index.html")
    return "\n".join(lines) + "\n"


def _thin(*arrays):
    step = max(1, len(arrays[0]) // MAX_PLOT_POINTS)
    return [a[::step] for a in arrays]


def _mark_events(axis, session: Session) -> None:
    """Safety STOP (red) and WARN (orange) lines; those of the bring-up before the session grey."""
    for event in session.events:
        if event["source"] == "safety" and event["level"] != "OK" and event["time"] >= -SESSION_MARGIN:
            before = session.started and event["time"] < 0
            color = "tab:gray" if before else "red" if event["level"] == "STOP" else "orange"
            axis.axvline(event["time"], color=color, linewidth=0.8, alpha=0.7, linestyle=":" if before else "-")


def time_window(session: Session) -> tuple[float, float]:
    """The plots' time axis: from shortly before the session start to shortly after its end."""
    first, last = session.recording
    if not session.started:
        return first, max(last, first + 1e-3)
    return max(first, -SESSION_MARGIN), max(min(last, session.end + SESSION_MARGIN), 1e-3)


def _shade_cycles(axis, session: Session, summary: dict) -> None:
    setpoint = session.setpoint
    if setpoint is not None and len(setpoint):
        phase = setpoint["phase"].astype(int)
        hold = np.isin(phase, (PHASE_HOLD_FLEXION, PHASE_HOLD_EXTENSION))
        edges = np.flatnonzero(np.diff(np.concatenate(([0], hold.astype(int), [0]))))
        for begin, end in zip(edges[::2], edges[1::2]):
            axis.axvspan(setpoint.time[begin], setpoint.time[end - 1], color="tab:gray", alpha=0.12, linewidth=0)
    for row in summary["cycles"]:
        axis.axvline(row["start"], color="tab:gray", linewidth=0.6, linestyle=":")
        axis.annotate(f"{row['cycle']}", (row["start"], 1.0), xycoords=("data", "axes fraction"),
                      xytext=(2, -10), textcoords="offset points", fontsize=7, color="tab:gray")


def write_plots(session: Session, summary: dict, out: pathlib.Path) -> list[str]:
    """The PNG plots (matplotlib Agg), time axes from the session start; returns the names written."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    written = []
    window = time_window(session)
    xlabel = "time since the session start [s]" if session.started else "time since the first message [s]"

    def save(figure, name):
        figure.tight_layout()
        figure.savefig(out / name, dpi=100)
        plt.close(figure)
        written.append(name)

    figure, axis = plt.subplots(figsize=(11, 4))
    if session.board is not None:
        t, angle = _thin(session.board.time, session.board["board_angle"])
        axis.plot(t, np.degrees(angle), label="board angle (measured)", linewidth=1.0)
    if session.setpoint is not None:
        t, angle = _thin(session.setpoint.time, session.setpoint["board_angle"])
        axis.plot(t, np.degrees(angle), "--", label="reference", linewidth=0.9)
    _shade_cycles(axis, session, summary)
    _mark_events(axis, session)
    axis.set(xlabel=xlabel, ylabel="board angle [deg] (+ flexion)", title="Board angle vs reference",
             xlim=window)
    if axis.get_legend_handles_labels()[0]:
        axis.legend(loc="upper right", fontsize=8)
    axis.grid(alpha=0.3)
    save(figure, PLOTS[0])

    figure, (speed_axis, accel_axis) = plt.subplots(2, 1, figsize=(11, 5.5), sharex=True)
    if session.board is not None:
        t, speed, accel = _thin(session.board.time, session.board["speed"], session.board["acceleration"])
        speed_axis.plot(t, speed, linewidth=0.9, label="|v_E|")
        accel_axis.plot(t, accel, linewidth=0.9, label="|a_E|")
    for axis, key, label in ((speed_axis, "speed", "speed [m/s]"),
                             (accel_axis, "acceleration", "acceleration [m/s^2]")):
        axis.axhline(summary["limits"][key]["value"], color="red", linestyle="--", label="limit")
        axis.set_ylabel(label)
        axis.grid(alpha=0.3)
        axis.legend(loc="upper right", fontsize=8)
        _mark_events(axis, session)
    speed_axis.set_title("Board point E: speed and acceleration with their limits")
    accel_axis.set(xlabel=xlabel, xlim=window)
    save(figure, PLOTS[1])

    figure, axis = plt.subplots(figsize=(11, 4.5))
    if session.torque is not None:
        for name in ("torque", "feedforward_torque", "feedback_torque"):
            t, values = _thin(session.torque.time, session.torque[name])
            axis.plot(t, values, linewidth=1.0 if name == "torque" else 0.7, label=name)
    if session.controller is not None:
        for name in ("inertial_torque", "gravity_torque", "damping_torque", "spring_torque",
                     "friction_torque", "coulomb_torque", "interaction_torque"):
            t, values = _thin(session.controller.time, session.controller[name])
            if np.any(values):
                axis.plot(t, values, linewidth=0.6, alpha=0.8, label=name)
    _mark_events(axis, session)
    axis.set(xlabel=xlabel, ylabel="crank torque [N*m]", title="Torque command and its parts", xlim=window)
    if axis.get_legend_handles_labels()[0]:
        axis.legend(loc="upper right", fontsize=7, ncol=3)
    axis.grid(alpha=0.3)
    save(figure, PLOTS[2])

    figure, axis = plt.subplots(figsize=(11, 3.5))
    if session.safety_levels is not None:
        t, level = _thin(session.safety_levels.time, session.safety_levels["level"])
        axis.step(t, level, where="post", label="safety level")
    colors = {"session": "tab:blue", "event": "tab:purple"}
    spacing = 0.04 * max(window[1] - window[0], 1e-3)   # labels closer than this would overlap
    last_label: dict[str, float] = {}
    for event in session.events:
        if not window[0] <= event["time"] <= window[1]:
            continue
        height = {"safety": 2.3, "session": 1.5, "event": 0.7}[event["source"]]
        color = ({"OK": "tab:green", "WARN": "orange"}.get(event["level"], "red")
                 if event["source"] == "safety" else colors[event["source"]])
        axis.plot([event["time"]], [height], "v", color=color)
        if event["time"] - last_label.get(event["source"], -math.inf) >= spacing:
            last_label[event["source"]] = event["time"]
            axis.annotate(event["text"][:32], (event["time"], height), fontsize=6, rotation=25,
                          xytext=(2, 4), textcoords="offset points", annotation_clip=True)
    axis.set_yticks([0, 1, 2], [LEVEL_NAMES[i] for i in range(3)])
    axis.set_ylim(-0.3, 3.2)
    axis.set(xlabel=xlabel, xlim=window, title="Safety level and events")
    axis.grid(alpha=0.3)
    save(figure, PLOTS[3])
    return written


def _jsonable(value):
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, (np.floating, np.integer, np.bool_)):
        return _jsonable(value.item())
    if isinstance(value, dict):
        return {k: _jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_jsonable(v) for v in value]
    return value


def summarize_bag(bag_path) -> tuple[dict, Session, Bag]:
    """Read the bag and summarize it (no files written); raises BagReadError when nothing is readable."""
    bag = Bag(bag_path)
    session = extract(bag)
    return _jsonable(summarize(session)), session, bag


def build_report(bag_path, out=None) -> tuple[dict, str, pathlib.Path]:
    """Read the bag, write every report file; returns (summary, text, output directory)."""
    summary, session, bag = summarize_bag(bag_path)
    text = format_summary(summary)
    if out is None:
        base = bag.path if bag.path.is_dir() else bag.path.parent
        out = base / "report"
    out = pathlib.Path(out)
    out.mkdir(parents=True, exist_ok=True)
    (out / "summary.txt").write_text(text)
    (out / "summary.json").write_text(json.dumps(summary, indent=1))
    plots = write_plots(session, summary, out)
    title = f"Session report: {summary['session'] or bag.path.name}"
    (out / "index.html").write_text(session_page(summary, [(out / p, CAPTIONS[p]) for p in plots], title))
    return summary, text, out


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="swingboard-report", description=__doc__.splitlines()[0],
                                     formatter_class=argparse.RawDescriptionHelpFormatter,
                                     epilog="\n".join(__doc__.splitlines()[2:5]))
    parser.add_argument("bag", nargs="?", help="bag directory (metadata.yaml + .mcap) or one .mcap file")
    parser.add_argument("--out", type=pathlib.Path, help="output directory (default <bag>/report, "
                                                          "with --course <DIR>/course)")
    parser.add_argument("--json", action="store_true", help="print the summary as JSON")
    parser.add_argument("--course", type=pathlib.Path, metavar="DIR",
                        help="build the course page from every bag under DIR")
    parser.add_argument("--course-id", help="with --course: only the sessions of this course id")
    parser.add_argument("--schema", nargs="?", const="session", choices=["session", "course"],
                        help="print the JSON Schema of summary.json (or course.json) and exit")
    args = parser.parse_args(argv)
    if args.schema:
        from .summary_schema import SCHEMAS
        print(json.dumps(SCHEMAS[args.schema], indent=1))
        return 0
    if args.course is not None:
        if args.bag:
            parser.error("give either a bag or --course DIR")
        from .course import main_course
        return main_course(args.course, args.out, args.course_id, args.json)
    if not args.bag:
        parser.error("a bag directory (or --course DIR) is needed")
    try:
        summary, text, out = build_report(args.bag, args.out)
    except BagReadError as error:
        print(f"swingboard-report: error: {error}", file=sys.stderr)
        return 2
    except OSError as error:
        print(f"swingboard-report: error: {error.filename or ''}: {error.strerror}", file=sys.stderr)
        return 2
    print(json.dumps(summary, indent=1) if args.json else text, end="" if not args.json else "\n")
    for problem in summary["problems"]:
        print(f"swingboard-report: warning: {problem}", file=sys.stderr)
    print(f"swingboard-report: report written to {out / 'index.html'}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
