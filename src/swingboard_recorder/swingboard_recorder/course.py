"""``swingboard-report --course DIR``: a patient's course of therapy from the bags under DIR.

Every bag directory under DIR (a directory with ``metadata.yaml`` or ``.mcap`` files; ``report``
directories are skipped) is summarized (its ``report/summary.json`` is reused when it is of the
current schema version and newer than the bag's files). Sessions are grouped by their course id
(the trajectory generator's ``course_id`` parameter; sessions without one form the group ``''``)
and ordered by their start. Written into ``--out`` (default ``DIR/course``): ``course.json``
(schema: :data:`swingboard_recorder.summary_schema.COURSE_SCHEMA`), one trend plot per course
and ``index.html`` (self-contained, prints on A4): per session its date, outcome, cycles, range
prescribed and achieved, interruptions (safety stops, pauses, load reversals) and a link to the
session's own report when one was written.
"""
from __future__ import annotations

import datetime
import json
import os
import pathlib
import sys
from typing import Any

from .bag_reader import BagReadError
from .report_html import embedded_image, esc, num, page, table
from .session_sheet import format_duration
from .summary_schema import COURSE_SCHEMA_ID, COURSE_SCHEMA_VERSION, SCHEMA_VERSION

SKIPPED_DIRECTORIES = {"report", "course", "logs"}


def find_bags(directory: pathlib.Path) -> list[pathlib.Path]:
    """Bag directories under ``directory`` (itself included), sorted by path."""
    bags = []
    for root, dirs, files in os.walk(directory):
        dirs[:] = sorted(d for d in dirs if d not in SKIPPED_DIRECTORIES and not d.startswith("."))
        if "metadata.yaml" in files or any(name.endswith(".mcap") for name in files):
            bags.append(pathlib.Path(root))
            dirs[:] = []      # a bag holds no further bags
    return sorted(bags)


def _cached_summary(bag: pathlib.Path) -> dict[str, Any] | None:
    path = bag / "report" / "summary.json"
    try:
        summary = json.loads(path.read_text())
        newest = max(p.stat().st_mtime for p in bag.iterdir() if p.is_file())
        if summary.get("schema_version") == SCHEMA_VERSION and path.stat().st_mtime >= newest:
            return summary
    except (OSError, ValueError, AttributeError):
        pass
    return None


def session_row(summary: dict[str, Any], bag: str) -> dict[str, Any]:
    """One session of a course: the figures the course page and course.json show."""
    o, a, p = summary["outcome"], summary["achieved"], summary["prescription"]
    end = summary["duration"]
    stops = 0
    previous = None
    for event in summary["events"]:
        if event["source"] == "safety":
            if event["level"] == "STOP" and previous != "STOP" and 0.0 <= event["time"] <= end + 1e-6:
                stops += 1
            previous = event["level"]
    pauses = sum(1 for e in summary["events"] if e["source"] == "session" and e.get("state") == "PAUSING"
                 and 0.0 <= e["time"] <= end + 1e-6)
    reversals = summary["resistance"]["count"]
    setting = {key: p.get(key) if isinstance(p.get(key), (int, float)) else None
               for key in ("flexion_deg", "extension_deg")}
    return {"bag": bag, "session": summary["session"], "started": summary["started"],
            "start_ns": summary["time_origin_ns"], "course_id": summary["course_id"],
            "profile": summary["profile"], "status": o["status"], "line": o["line"],
            "cycles_completed": o["cycles_completed"], "cycles_prescribed": o["cycles_prescribed"],
            "duration": summary["duration"],
            "prescribed_flexion_deg": setting["flexion_deg"], "prescribed_extension_deg": setting["extension_deg"],
            "flexion_deg": a["flexion_deg"], "extension_deg": a["extension_deg"],
            "interruptions": stops + pauses + reversals, "safety_stops": stops, "load_reversals": reversals,
            "pauses": pauses, "problems": summary["problems"]}


def collect(directory: pathlib.Path, course_id: str | None = None) -> dict[str, Any]:
    """The course document (course.json) of every bag under ``directory``."""
    from .report import summarize_bag

    directory = pathlib.Path(directory)
    courses: dict[str, list[dict[str, Any]]] = {}
    unreadable = []
    for bag in find_bags(directory):
        relative = str(bag.relative_to(directory)) if bag != directory else "."
        summary = _cached_summary(bag)
        if summary is None:
            try:
                summary = summarize_bag(bag)[0]
            except (BagReadError, OSError) as error:
                unreadable.append({"bag": relative, "error": str(error)})
                continue
        if course_id is not None and summary["course_id"] != course_id:
            continue
        courses.setdefault(summary["course_id"], []).append(session_row(summary, relative))
    for rows in courses.values():
        rows.sort(key=lambda row: (row["start_ns"], row["bag"]))
    return {"schema": COURSE_SCHEMA_ID, "schema_version": COURSE_SCHEMA_VERSION, "directory": str(directory),
            "courses": [{"course_id": cid, "sessions": courses[cid]} for cid in sorted(courses)],
            "unreadable": unreadable}


def _date(row: dict[str, Any]) -> str:
    if not row["start_ns"]:
        return row["started"] or "-"
    moment = datetime.datetime.fromtimestamp(row["start_ns"] * 1e-9, tz=datetime.timezone.utc)
    return moment.strftime("%Y-%m-%d %H:%M")


def trend_plot(course: dict[str, Any], path: pathlib.Path) -> None:
    """Range achieved per session (with the settings) above the cycles completed per session."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows = course["sessions"]
    x = list(range(1, len(rows) + 1))
    figure, (range_axis, cycle_axis) = plt.subplots(2, 1, figsize=(10, 5.6), sharex=True,
                                                    gridspec_kw={"height_ratios": [2, 1]})
    for key, color, name in (("flexion_deg", "tab:blue", "flexion"), ("extension_deg", "tab:orange", "extension")):
        values = [row[key] if row[key] is not None else float("nan") for row in rows]
        setting = [row[f"prescribed_{key}"] if row[f"prescribed_{key}"] is not None else float("nan")
                   for row in rows]
        range_axis.plot(x, values, "-", color=color, label=f"{name} achieved", linewidth=1.4)
        range_axis.plot(x, setting, "--", color=color, alpha=0.6, label=f"{name} setting", linewidth=1.0)
        for xi, value, row in zip(x, values, rows):
            marker = "o" if row["status"] == "completed" else "X"
            range_axis.plot([xi], [value], marker, color=color, markersize=7 if marker == "X" else 5)
    range_axis.set(ylabel="range [deg]", title="Range achieved per session (o completed, X stopped/incomplete)")
    range_axis.grid(alpha=0.3)
    range_axis.legend(loc="lower right", fontsize=8, ncol=2)
    colors = {"completed": "tab:green", "stopped": "tab:red", "incomplete": "tab:orange", "not_started": "tab:gray"}
    cycle_axis.bar(x, [row["cycles_completed"] for row in rows], color=[colors[row["status"]] for row in rows],
                   label="cycles completed")
    prescribed = [row["cycles_prescribed"] or 0 for row in rows]
    cycle_axis.plot(x, prescribed, "_", color="black", markersize=22, markeredgewidth=2, label="prescribed")
    cycle_axis.set(ylabel="cycles", xlabel="session")
    cycle_axis.set_xticks(x, [f"{i}\n{_date(row)[:10]}" for i, row in zip(x, rows)], fontsize=7)
    cycle_axis.grid(alpha=0.3, axis="y")
    cycle_axis.legend(loc="upper left", fontsize=8)
    figure.tight_layout()
    figure.savefig(path, dpi=100)
    plt.close(figure)


def _report_link(directory: pathlib.Path, out: pathlib.Path, row: dict[str, Any]) -> str:
    target = directory / row["bag"] / "report" / "index.html"
    if not target.is_file():
        return esc(row["session"] or row["bag"])
    return f'<a href="{esc(os.path.relpath(target, out))}">{esc(row["session"] or row["bag"])}</a>'


def course_page(document: dict[str, Any], directory: pathlib.Path, out: pathlib.Path,
                plots: dict[str, pathlib.Path]) -> str:
    """The course page HTML (self-contained: the trend plots are embedded)."""
    body = ["<header><h1>Course of therapy</h1>"
            f"<p class=\"meta\">sessions under {esc(document['directory'])}</p></header>"]
    for index, course in enumerate(document["courses"]):
        rows = course["sessions"]
        name = course["course_id"] or "(sessions without a course id)"
        done = sum(1 for r in rows if r["status"] == "completed")
        first, last = rows[0], rows[-1]
        gained = ""
        if first["flexion_deg"] is not None and last["flexion_deg"] is not None and len(rows) > 1:
            gained = (f" Range from the first to the last session: flexion {num(first['flexion_deg'])} -> "
                      f"{num(last['flexion_deg'])} deg, extension {num(first['extension_deg'])} -> "
                      f"{num(last['extension_deg'])} deg.")
        body.append(f"<section><h2>Course {esc(name)}</h2>"
                    f"<p>{len(rows)} sessions, {_date(first)} to {_date(last)}: {done} completed, "
                    f"{len(rows) - done} stopped or incomplete.{esc(gained)}</p>")
        table_rows, classes = [], []
        for number, row in enumerate(rows, 1):
            cycles = (f"{row['cycles_completed']} of {row['cycles_prescribed']}" if row["cycles_prescribed"]
                      else str(row["cycles_completed"]))
            interruptions = ", ".join(f"{n} {what}" for n, what in ((row["safety_stops"], "safety stop"),
                                                                     (row["pauses"], "pause"),
                                                                     (row["load_reversals"], "load reversal"))
                                      if n) or "none"
            table_rows.append([str(number), esc(_date(row)), _report_link(directory, out, row), esc(row["line"]),
                               esc(cycles), f"{num(row['prescribed_flexion_deg'])} / {num(row['flexion_deg'])}",
                               f"{num(row['prescribed_extension_deg'])} / {num(row['extension_deg'])}",
                               esc(format_duration(row["duration"])), esc(interruptions)])
            classes.append("" if row["status"] == "completed" else "notdone")
        body.append(table(["#", "date (UTC)", "session", "outcome", "cycles", "flexion set / achieved (deg)",
                           "extension set / achieved (deg)", "duration", "interruptions"], table_rows,
                          numeric=(0,), row_classes=classes, raw=True))
        if course["course_id"] in plots:
            body.append(embedded_image(plots[course["course_id"]], f"trend {name}",
                                       "Range achieved per session against the setting; cycles completed "
                                       "per session (green completed, red stopped, orange incomplete)."))
        body.append("</section>")
    if not document["courses"]:
        body.append("<p>No readable session bag was found.</p>")
    if document["unreadable"]:
        body.append("<section><h2>Bags that could not be read</h2>" +
                    table(["bag", "error"], [[u["bag"], u["error"]] for u in document["unreadable"]]) + "</section>")
    footer = (f"swingboard-report --course &middot; course.json schema {COURSE_SCHEMA_ID} version "
              f"{COURSE_SCHEMA_VERSION}")
    return page("Course of therapy", "\n".join(body), footer)


def build_course(directory, out=None, course_id: str | None = None) -> tuple[dict[str, Any], pathlib.Path]:
    """Write course.json, the trend plots and index.html; returns (document, output directory)."""
    directory = pathlib.Path(directory)
    if not directory.is_dir():
        raise NotADirectoryError(f"{directory}: not a directory")
    out = pathlib.Path(out) if out is not None else directory / "course"
    document = collect(directory, course_id)
    out.mkdir(parents=True, exist_ok=True)
    plots = {}
    for index, course in enumerate(document["courses"]):
        path = out / f"trend_{index + 1}.png"
        trend_plot(course, path)
        plots[course["course_id"]] = path
    (out / "course.json").write_text(json.dumps(document, indent=1))
    (out / "index.html").write_text(course_page(document, directory, out, plots))
    return document, out


def main_course(directory, out, course_id, as_json: bool) -> int:
    try:
        document, out = build_course(directory, out, course_id)
    except OSError as error:
        print(f"swingboard-report: error: {error}", file=sys.stderr)
        return 2
    if as_json:
        print(json.dumps(document, indent=1))
    else:
        for course in document["courses"]:
            print(f"course {course['course_id'] or '(none)'}: {len(course['sessions'])} sessions")
            for row in course["sessions"]:
                print(f"  {_date(row)}  {row['session']}: {row['line']}")
    for entry in document["unreadable"]:
        print(f"swingboard-report: warning: {entry['bag']}: {entry['error']}", file=sys.stderr)
    print(f"swingboard-report: course page written to {out / 'index.html'}", file=sys.stderr)
    return 0
