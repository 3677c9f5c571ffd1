"""``swingboard-report BAG [--out DIR] [--json]``: the session report of a recorded bag.

Writes ``summary.txt``, ``summary.json``, four PNG plots and ``index.html`` (one page showing
them) into ``--out`` (default ``<bag>/report``), and prints the summary text (or, with ``--json``,
the summary as JSON) on stdout. Damaged bags are reported as far as they can be read, with every
problem listed; a bag with nothing readable is one error line on stderr and exit code 2.
"""
from __future__ import annotations

import argparse
import html
import json
import math
import pathlib
import sys

import numpy as np

from .bag_reader import Bag, BagReadError
from .session_analysis import LEVEL_NAMES, Session, extract, jerk, summarize

MAX_PLOT_POINTS = 20000
PLOTS = ("board_angle.png", "board_point.png", "torque.png", "events.png")


def _fmt(value: float, digits: int = 3) -> str:
    return f"{value:.{digits}g}" if abs(value) < 1e4 else f"{value:.0f}"


def format_summary(summary: dict) -> str:
    """The therapist/engineer-readable text of a :func:`summarize` result."""
    lines = [f"swingboard session report: {summary['session'] or '(no session record)'}",
             f"started {summary['started'] or 'unknown'}, {summary['duration']:.1f} s recorded"]
    lines.append("messages: " + ", ".join(f"{t} {n}" for t, n in summary["topic_counts"].items()))
    cycles = summary["cycles"]
    lines.append(f"\ncycles: {len(cycles)}")
    for row in cycles:
        reach = (f"flexion {row['flexion_deg']:+.1f} deg, extension {row['extension_deg']:+.1f} deg"
                 if "flexion_deg" in row else "no board state")
        lines.append(f"  cycle {row['cycle']:3d}  {row['start']:8.2f}-{row['end']:8.2f} s  {reach}")
    if "board_angle_deg" in summary:
        lines.append(f"board angle range: {summary['board_angle_deg']['min']:+.1f} .. "
                     f"{summary['board_angle_deg']['max']:+.1f} deg")
    units = {"speed": "m/s", "acceleration": "m/s^2", "jerk": "m/s^3"}
    if "board_point" in summary:
        lines.append("\nboard point E (peak, limit, time over limit):")
        for key, row in summary["board_point"].items():
            source = summary["limits"][key]["source"]
            lines.append(f"  {key:12s} {_fmt(row['peak'])} {units[key]} at {row['at']:.2f} s, "
                         f"limit {_fmt(row['limit'])} ({source}), over limit {row['time_over_limit']:.3f} s")
    if "tracking" in summary:
        lines.append(f"\ntracking error while torque was given ({summary['tracking']['samples']} samples):")
        for key in ("board_angle_error_deg", "crank_angle_error_deg"):
            row = summary["tracking"][key]
            lines.append(f"  {key[:-4]:18s} rms {row['rms']:.3f} deg, p95 {row['p95']:.3f} deg, "
                         f"max {row['max']:.3f} deg")
    if "torque_command" in summary:
        lines.append("\ntorque at the crank (rms / p95 / max of |value|, N*m):")
        for name, row in summary["torque_command"].items():
            if isinstance(row, dict):
                lines.append(f"  {name:20s} {row['rms']:.3f} / {row['p95']:.3f} / {row['max']:.3f}")
        lines.append(f"  saturated {100 * summary['torque_command']['saturated_fraction']:.1f} % of commands")
    if "torque_parts" in summary:
        for name, row in summary["torque_parts"].items():
            lines.append(f"  {name:20s} {row['rms']:.3f} / {row['p95']:.3f} / {row['max']:.3f}")
    if "energy" in summary:
        lines.append("\nmechanical work at the crank (torque x crank velocity), J:")
        for name, row in summary["energy"].items():
            lines.append(f"  {name:10s} given {row['positive']:.2f}, taken back {row['negative']:.2f}, "
                         f"net {row['net']:.2f}")
    lines.append(f"\nevents: {len(summary['events'])}")
    for event in summary["events"]:
        detail = (f"{event['level']} cat {event['stop_category']}{' latched' if event['latched'] else ''}: "
                  if event["source"] == "safety" else "")
        lines.append(f"  {event['time']:9.3f} s  {event['source']:8s} {detail}{event['text']}")
    if summary["problems"]:
        lines.append("\nproblems with the bag:")
        lines.extend(f"  {p}" for p in summary["problems"])
    return "\n".join(lines) + "\n"


def _thin(*arrays):
    step = max(1, len(arrays[0]) // MAX_PLOT_POINTS)
    return [a[::step] for a in arrays]


def _mark_events(axis, session: Session) -> None:
    for event in session.events:
        if event["source"] == "safety" and event["level"] != "OK":
            axis.axvline(event["time"], color="red" if event["level"] == "STOP" else "orange",
                         linewidth=0.8, alpha=0.7)


def write_plots(session: Session, summary: dict, out: pathlib.Path) -> list[str]:
    """The four PNG plots (matplotlib Agg); returns the names written."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    written = []

    def save(figure, name):
        figure.tight_layout()
        figure.savefig(out / name, dpi=110)
        plt.close(figure)
        written.append(name)

    figure, axis = plt.subplots(figsize=(11, 4))
    if session.board is not None:
        t, angle = _thin(session.board.time, session.board["board_angle"])
        axis.plot(t, np.degrees(angle), label="board angle (measured)", linewidth=0.9)
    if session.setpoint is not None:
        t, angle = _thin(session.setpoint.time, session.setpoint["board_angle"])
        axis.plot(t, np.degrees(angle), "--", label="reference", linewidth=0.9)
    _mark_events(axis, session)
    axis.set(xlabel="time [s]", ylabel="board angle [deg]", title="Board angle vs reference")
    axis.legend(loc="upper right")
    axis.grid(alpha=0.3)
    save(figure, PLOTS[0])

    figure, (speed_axis, accel_axis) = plt.subplots(2, 1, figsize=(11, 6), sharex=True)
    if session.board is not None:
        t, speed, accel, board_jerk = _thin(session.board.time, session.board["speed"],
                                            session.board["acceleration"], jerk(session.board))
        speed_axis.plot(t, speed, linewidth=0.9, label="|v_E|")
        accel_axis.plot(t, accel, linewidth=0.9, label="|a_E|")
    for axis, key, label in ((speed_axis, "speed", "speed [m/s]"),
                             (accel_axis, "acceleration", "acceleration [m/s^2]")):
        axis.axhline(summary["limits"][key]["value"], color="red", linestyle="--", label="limit")
        axis.set_ylabel(label)
        axis.grid(alpha=0.3)
        axis.legend(loc="upper right")
        _mark_events(axis, session)
    speed_axis.set_title("Board point E: speed and acceleration with their limits")
    accel_axis.set_xlabel("time [s]")
    save(figure, PLOTS[1])

    figure, axis = plt.subplots(figsize=(11, 4.5))
    if session.torque is not None:
        for name in ("torque", "feedforward_torque", "feedback_torque"):
            t, values = _thin(session.torque.time, session.torque[name])
            axis.plot(t, values, linewidth=1.0 if name == "torque" else 0.7, label=name)
    if session.controller is not None:
        for name in ("inertial_torque", "gravity_torque", "damping_torque", "spring_torque",
                     "friction_torque", "coulomb_torque"):
            t, values = _thin(session.controller.time, session.controller[name])
            if np.any(values):
                axis.plot(t, values, linewidth=0.6, alpha=0.8, label=name)
    _mark_events(axis, session)
    axis.set(xlabel="time [s]", ylabel="crank torque [N*m]", title="Torque command and its parts")
    axis.legend(loc="upper right", fontsize=7, ncol=3)
    axis.grid(alpha=0.3)
    save(figure, PLOTS[2])

    figure, axis = plt.subplots(figsize=(11, 3.5))
    if session.safety_levels is not None:
        t, level = _thin(session.safety_levels.time, session.safety_levels["level"])
        axis.step(t, level, where="post", label="safety level")
    colors = {"session": "tab:blue", "event": "tab:purple"}
    spacing = 0.04 * max(session.duration, 1e-3)   # labels closer than this would overlap
    last_label: dict[str, float] = {}
    for event in session.events:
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
    axis.set_xlim(0, max(session.duration, 1e-3) * 1.02)
    axis.set(xlabel="time [s]", title="Safety level and events (every event marked; labels thinned, "
                                      "full list in the summary)")
    axis.grid(alpha=0.3)
    save(figure, PLOTS[3])
    return written


def write_html(summary_text: str, plots: list[str], out: pathlib.Path, title: str) -> pathlib.Path:
    """One page with the summary and the plots."""
    images = "\n".join(f'<figure><img src="{html.escape(p)}" alt="{html.escape(p)}"></figure>'
                       for p in plots)
    page = (f"<!DOCTYPE html>\n<html><head><meta charset=\"utf-8\"><title>{html.escape(title)}</title>"
            "<style>body{font-family:sans-serif;margin:2em;max-width:1300px}"
            "pre{background:#f4f4f4;padding:1em;overflow-x:auto}img{max-width:100%}</style></head>"
            f"<body><h1>{html.escape(title)}</h1>\n<pre>{html.escape(summary_text)}</pre>\n{images}\n"
            "</body></html>\n")
    path = out / "index.html"
    path.write_text(page)
    return path


def _jsonable(value):
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, dict):
        return {k: _jsonable(v) for k, v in value.items()}
    if isinstance(value, list):
        return [_jsonable(v) for v in value]
    return value


def build_report(bag_path, out=None) -> tuple[dict, str, pathlib.Path]:
    """Read the bag, write every report file; returns (summary, text, output directory)."""
    bag = Bag(bag_path)
    session = extract(bag)
    summary = _jsonable(summarize(session))
    text = format_summary(summary)
    if out is None:
        base = bag.path if bag.path.is_dir() else bag.path.parent
        out = base / "report"
    out = pathlib.Path(out)
    out.mkdir(parents=True, exist_ok=True)
    (out / "summary.txt").write_text(text)
    (out / "summary.json").write_text(json.dumps(summary, indent=1))
    plots = write_plots(session, summary, out)
    write_html(text, plots, out, f"swingboard session {summary['session'] or bag.path.name}")
    return summary, text, out


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="swingboard-report", description=__doc__.splitlines()[0])
    parser.add_argument("bag", help="bag directory (metadata.yaml + .mcap) or one .mcap file")
    parser.add_argument("--out", type=pathlib.Path, help="output directory (default <bag>/report)")
    parser.add_argument("--json", action="store_true", help="print the summary as JSON")
    args = parser.parse_args(argv)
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
