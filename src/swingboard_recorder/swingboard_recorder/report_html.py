"""Self-contained HTML pages of the reports: the session page and the shared page frame.

A page has its style sheet inline and its plots embedded as ``data:`` PNG images, so it works
opened from disk, offline, mailed as one file. The print style (A4, no screen-only parts,
tables not cut inside a row, collapsed sections opened before printing) makes it a session
sheet on paper.
"""
from __future__ import annotations

import base64
import html
import math
import pathlib
from typing import Any, Iterable

from . import event_groups
from .session_sheet import format_duration

STYLE = """
:root{--ok:#1b7f3b;--stop:#b3261e;--warn:#a65b00;--muted:#5f6368;--line:#d9dce1;--head:#f1f3f4}
*{box-sizing:border-box}
body{font-family:"DejaVu Sans",Helvetica,Arial,sans-serif;color:#202124;margin:1.5em auto;max-width:1150px;
 padding:0 1em;line-height:1.35;font-size:15px}
h1{font-size:1.5em;margin:0 0 .2em}h2{font-size:1.2em;margin:1.4em 0 .4em;border-bottom:2px solid var(--line);
 padding-bottom:.15em}h3{font-size:1.02em;margin:1em 0 .3em}
.meta{color:var(--muted);margin:0 0 .8em}
.outcome{border-left:8px solid var(--muted);background:#f8f9fa;padding:.7em 1em;margin:.6em 0 1em;font-size:1.15em}
.outcome.completed{border-color:var(--ok);background:#eef7f0}.outcome.stopped{border-color:var(--stop);background:#fcefee}
.outcome.incomplete,.outcome.not_started{border-color:var(--warn);background:#fdf4e7}
.outcome b{display:block;font-size:.75em;letter-spacing:.06em;text-transform:uppercase;color:var(--muted)}
table{border-collapse:collapse;margin:.3em 0 .8em;font-size:.92em}
th,td{border:1px solid var(--line);padding:.25em .55em;text-align:left;vertical-align:top}
th{background:var(--head);font-weight:600}td.n,th.n{text-align:right;font-variant-numeric:tabular-nums}
tr.notdone td{color:var(--stop)}tr.pre td{color:var(--muted)}td{font-variant-numeric:tabular-nums}
td.n{white-space:nowrap}
.sev{font-weight:600;white-space:nowrap}.sev.safety{color:var(--stop)}.sev.warning{color:var(--warn)}
.sev.info{color:var(--muted)}
.grid{display:flex;flex-wrap:wrap;gap:0 2em}
.note{color:var(--muted);font-size:.88em}
details{margin:.4em 0 1em}summary{cursor:pointer;color:#1a73e8}
figure{margin:.6em 0 1.2em}figure img{max-width:100%;height:auto;border:1px solid var(--line)}
figcaption{color:var(--muted);font-size:.88em}
footer{color:var(--muted);font-size:.8em;margin-top:2em;border-top:1px solid var(--line);padding-top:.4em}
@page{size:A4;margin:14mm}
@media print{body{margin:0;max-width:none;font-size:10pt;padding:0}
 h2{break-after:avoid}tr,figure,.outcome{break-inside:avoid}table{font-size:8pt}th,td{padding:.15em .3em}
 summary{color:#202124}.screen{display:none}figure img{border:none}
 section.plots{break-before:page}}
"""
# Collapsed sections would print closed: open them for printing.
SCRIPT = ("window.addEventListener('beforeprint',function(){document.querySelectorAll('details')"
          ".forEach(function(d){d.open=true})});")


def esc(value: Any) -> str:
    return html.escape(str(value), quote=True)


def num(value: Any, digits: int = 1, unit: str = "") -> str:
    """A number for a table cell (``-`` for none)."""
    if value is None or (isinstance(value, float) and not math.isfinite(value)):
        return "-"
    if isinstance(value, bool):
        return "yes" if value else "no"
    if isinstance(value, int):
        return f"{value}{unit}"
    return f"{value:.{digits}f}{unit}"


def sig(value: Any, digits: int = 3) -> str:
    if value is None or (isinstance(value, float) and not math.isfinite(value)):
        return "-"
    return f"{value:.{digits}g}" if abs(value) < 1e4 else f"{value:.0f}"


def table(header: Iterable[str], rows: Iterable[Iterable[str]], numeric: Iterable[int] = (),
          row_classes: Iterable[str] | None = None, raw: bool = False) -> str:
    """An HTML table; cells are escaped unless ``raw``; ``numeric`` column indexes align right."""
    numeric = set(numeric)
    head = "".join(f'<th class="n">{esc(h)}</th>' if i in numeric else f"<th>{esc(h)}</th>"
                   for i, h in enumerate(header))
    body = []
    classes = list(row_classes) if row_classes is not None else None
    for r, row in enumerate(rows):
        cells = "".join((f'<td class="n">' if i in numeric else "<td>") + (cell if raw else esc(cell)) + "</td>"
                        for i, cell in enumerate(row))
        klass = f' class="{classes[r]}"' if classes and classes[r] else ""
        body.append(f"<tr{klass}>{cells}</tr>")
    return f"<table><thead><tr>{head}</tr></thead><tbody>{''.join(body)}</tbody></table>"


def embedded_image(path: pathlib.Path, alt: str, caption: str = "") -> str:
    data = base64.b64encode(path.read_bytes()).decode("ascii")
    cap = f"<figcaption>{esc(caption)}</figcaption>" if caption else ""
    return f'<figure><img src="data:image/png;base64,{data}" alt="{esc(alt)}">{cap}</figure>'


def page(title: str, body: str, footer: str) -> str:
    return (f'<!DOCTYPE html>\n<html lang="en"><head><meta charset="utf-8">'
            f'<meta name="viewport" content="width=device-width, initial-scale=1">'
            f"<title>{esc(title)}</title><style>{STYLE}</style><script>{SCRIPT}</script></head>"
            f"<body>\n{body}\n<footer>{footer}</footer></body></html>\n")


def _time(value: Any) -> str:
    return "-" if value is None else f"{value:.1f} s"


def _span(first: float, last: float) -> str:
    return f"{first:.1f} s" if abs(last - first) < 0.05 else f"{first:.1f} - {last:.1f} s"


def _key_figures(summary: dict[str, Any]) -> str:
    p, a, o = summary["prescription"], summary["achieved"], summary["outcome"]

    def both(setting, prescribed_cycle, achieved_value, digits=1):
        set_text = num(setting, digits) if isinstance(setting, (int, float)) else "-"
        return [set_text, num(prescribed_cycle, digits), num(achieved_value, digits)]

    cycles = (f"{o['cycles_completed']} of {o['cycles_prescribed']}" if o["cycles_prescribed"]
              else str(o["cycles_completed"]))
    rows = [["Flexion (deg)", *both(p.get("flexion_deg"), a["prescribed_flexion_deg"], a["flexion_deg"])],
            ["Extension (deg)", *both(p.get("extension_deg"), a["prescribed_extension_deg"], a["extension_deg"])],
            ["Speed (deg/s)", num(p.get("board_speed_deg_s")) if p.get("speed_mode") != "cycle_period"
             else f"cycle {num(p.get('cycle_period'))} s", "-", num(a["speed_deg_s"])],
            ["Hold at flexion (s)", num(p.get("hold_flexion")), "-", num(a["hold_flexion"])],
            ["Hold at extension (s)", num(p.get("hold_extension")), "-", num(a["hold_extension"])],
            ["Cycles completed", num(p.get("cycles")) if p.get("cycles") else "not bounded", "-", cycles],
            ["Duration", format_duration(p["session_duration"]) if p.get("session_duration") else "-", "-",
             format_duration(a["duration"])]]
    note = ('<p class="note">Setting: the trajectory generator\'s parameter at its start. Largest given: the '
            "largest reference the generator gave in any cycle (warm-up and load reversals give less). "
            "Achieved: largest measured board angle of any cycle; speed and holds: mean over the cycles.</p>")
    return table(["", "setting", "largest given", "achieved"], rows, numeric=(1, 2, 3)) + note


def _cycle_table(summary: dict[str, Any]) -> str:
    rows, classes = [], []
    for c in summary["cycles"]:
        rows.append([str(c["cycle"]), f"{c['start']:.1f} - {c['end']:.1f}", num(c["prescribed_flexion_deg"]),
                     num(c.get("flexion_deg")), num(c["prescribed_extension_deg"]), num(c.get("extension_deg")),
                     num(c["prescribed_speed_deg_s"]), num(c.get("speed_deg_s")), num(c["hold_flexion"]),
                     num(c["hold_extension"]), num(c.get("peak_interaction_torque"), 2),
                     "yes" if c["completed"] else "no"])
        classes.append("" if c["completed"] else "notdone")
    if not rows:
        return '<p class="note">No therapy cycle was recorded.</p>'
    return table(["cycle", "time (s)", "flexion given", "flexion reached", "extension given",
                  "extension reached", "speed given (deg/s)", "speed reached (deg/s)", "hold flex. (s)",
                  "hold ext. (s)", "peak interaction (N*m)", "completed"], rows,
                 numeric=range(1, 11), row_classes=classes)


def _load_and_resistance(summary: dict[str, Any]) -> str:
    parts = []
    load = summary["load"]
    if load is None:
        parts.append("<p>Patient load: no estimate recorded.</p>")
    else:
        parts.append(f"<p>Patient load identified: <b>{num(load['mass'], 2)} kg</b> "
                     f"(&plusmn; {num(load['mass_stddev'], 2)} kg) at {num(load['com_distance'], 3)} m from D "
                     f"(&plusmn; {num(load['com_distance_stddev'], 3)} m), estimate at {load['time']:.1f} s, "
                     f"{'used' if load['enabled'] else 'not used'} in the feed-forward"
                     f"{'' if load['excited'] else ', data not rich enough to update it'}.</p>")
    r = summary["resistance"]
    if r["peak_interaction_torque"] is not None:
        limit = f" (safety limit {num(r['limit'], 1)} N*m)" if r["limit"] is not None else ""
        parts.append(f"<p>Largest patient interaction torque: {num(r['peak_interaction_torque'], 2)} N*m at "
                     f"{r['at']:.1f} s, cycle {r['cycle']}{limit}.</p>")
    if r["count"]:
        parts.append(f"<p>Load reversals (patient resistance): <b>{r['count']}</b></p>")
        parts.append(table(["time", "cycle", "reason"],
                           [[_time(x["time"]), str(x["cycle"]), x["reason"] or "-"] for x in r["reversals"]],
                           numeric=(0, 1)))
    else:
        parts.append("<p>Load reversals: none.</p>")
    return "".join(parts)


def _events(summary: dict[str, Any]) -> str:
    groups = summary["event_groups"]
    totals = event_groups.counts(groups)
    intro = (f"<p>{sum(totals.values())} events: {totals['safety']} safety, {totals['warning']} warnings, "
             f"{totals['info']} other, in {len(groups)} rows (repeats counted once, numbers as their range). "
             "Times in s from the session start; grey rows: before the session started (bring-up).</p>")
    rows = [[f'<span class="sev {g["severity"]}">{esc(g["severity"])}</span>', esc(g["node"] or g["source"]),
             esc(g["text"]), str(g["count"]), esc(_span(g["first"], g["last"]))] for g in groups]
    grouped = table(["kind", "from", "what", "count", "when"], rows, numeric=(3, 4), raw=True,
                    row_classes=["pre" if g["last"] < 0 else "" for g in groups])
    full = table(["time (s)", "kind", "from", "text"],
                 [[f"{e['time']:.3f}", event_groups.severity(e), e.get("node") or e["source"],
                   event_groups.label(e)] for e in summary["events"]], numeric=(0,))
    return (intro + grouped + f"<details><summary>All {len(summary['events'])} events in order</summary>"
            f"{full}</details>")


def _engineering(summary: dict[str, Any]) -> str:
    parts = []
    units = {"speed": "m/s", "acceleration": "m/s²", "jerk": "m/s³"}
    if "board_point" in summary:
        rows = []
        for key, row in summary["board_point"].items():
            share = row["peak"] / row["limit"] if row["limit"] else math.nan
            rows.append([key, f"{sig(row['peak'])} {units[key]}", f"{row['at']:.2f} s",
                         f"{sig(row['limit'])} {units[key]}", f"{100 * share:.0f} %",
                         f"{row['time_over_limit']:.3f} s", summary["limits"][key]["source"]])
        parts.append("<h3>Board point E against its limits</h3>" +
                     table(["", "peak", "at", "limit", "peak/limit", "time over limit", "limit from"], rows,
                           numeric=(1, 2, 3, 4, 5)) +
                     '<p class="note">Jerk is the derivative of the recorded E acceleration smoothed over '
                     "10 ms (an estimate).</p>")
    if "tracking" in summary:
        t = summary["tracking"]
        rows = [[key.removesuffix("_deg").replace("_", " "), f"{t[key]['rms']:.3f}", f"{t[key]['p95']:.3f}",
                 f"{t[key]['max']:.3f}"] for key in ("board_angle_error_deg", "crank_angle_error_deg")]
        parts.append(f"<h3>Tracking error while torque was given ({t['samples']} samples, deg)</h3>" +
                     table(["", "rms", "p95", "max"], rows, numeric=(1, 2, 3)))
    if "torque_command" in summary or "torque_parts" in summary:
        rows = []
        for name, row in list(summary.get("torque_command", {}).items()) + list(summary.get("torque_parts", {}).items()):
            if isinstance(row, dict) and (row["max"] > 0 or name in ("torque", "feedforward_torque", "feedback_torque")):
                rows.append([name.replace("_", " "), f"{row['rms']:.3f}", f"{row['p95']:.3f}", f"{row['max']:.3f}"])
        saturated = summary.get("torque_command", {}).get("saturated_fraction")
        note = (f'<p class="note">Command saturated in {100 * saturated:.1f} % of the commands; parts that '
                "stayed zero are left out.</p>") if saturated is not None else ""
        parts.append("<h3>Torque at the crank (|value|, N*m)</h3>" +
                     table(["", "rms", "p95", "max"], rows, numeric=(1, 2, 3)) + note)
    if "energy" in summary:
        rows = [[name, f"{row['positive']:.2f}", f"{row['negative']:.2f}", f"{row['net']:.2f}"]
                for name, row in summary["energy"].items()]
        parts.append("<h3>Mechanical work at the crank (J)</h3>" +
                     table(["torque", "given", "taken back", "net"], rows, numeric=(1, 2, 3)))
    timing = [t for t in summary["timing"] if t["timing"]]
    others = [t for t in summary["timing"] if not t["timing"]]

    def health_rows(entries):
        rows = []
        for t in entries:
            values = ", ".join(f"{k} {v['last']}" + (f" (max {sig(v['max'])})" if v["max"] is not None
                                                     and v["last"] != sig(v["max"]) else "")
                               for k, v in list(t["values"].items())[:6])
            rows.append([t["name"], t["worst_level"], f"{100 * t['not_ok_fraction']:.0f} %", t["last_message"],
                         values])
        return rows

    header = ["status", "worst", "not OK", "last message", "values (last, max)"]
    if timing:
        parts.append("<h3>Timing health of the nodes (/diagnostics)</h3>" + table(header, health_rows(timing),
                                                                                   numeric=(2,)))
    else:
        parts.append("<h3>Timing health of the nodes</h3><p>No timing diagnostics were recorded.</p>")
    if others:
        parts.append(f"<details><summary>Other node diagnostics ({len(others)} statuses)</summary>"
                     + table(header, health_rows(others), numeric=(2,)) + "</details>")
    counts = ", ".join(f"{topic} {n}" for topic, n in summary["topic_counts"].items())
    parts.append(f'<p class="note">Messages read: {esc(counts)}. Recording from {summary["recording"]["start"]:.1f} s '
                 f'to {summary["recording"]["end"]:.1f} s on the session axis.</p>')
    return "".join(parts)


def session_page(summary: dict[str, Any], plots: list[tuple[pathlib.Path, str]], title: str) -> str:
    """The session report page (see the module docstring); ``plots`` = ``[(png path, caption), ...]``."""
    o = summary["outcome"]
    meta = [f"course {esc(summary['course_id'])}" if summary["course_id"] else "no course id",
            f"profile {esc(summary['profile'])}" if summary["profile"] else "",
            f"recorded {esc(summary['started'])}" if summary["started"] else "",
            f"session {format_duration(summary['duration'])}"]
    problems = ""
    if summary["problems"]:
        problems = ('<section><h2>Problems with the bag</h2><ul>' +
                    "".join(f"<li>{esc(p)}</li>" for p in summary["problems"]) + "</ul></section>")
    body = [
        f"<header><h1>{esc(title)}</h1><p class=\"meta\">{' &middot; '.join(m for m in meta if m)}</p></header>",
        f'<section class="outcome {esc(o["status"])}"><b>Outcome</b>{esc(o["line"])}</section>',
        problems,
        "<section><h2>Therapy: prescribed and achieved</h2>", _key_figures(summary),
        "<h3>Per cycle</h3>", _cycle_table(summary),
        "<h3>Patient load and resistance</h3>", _load_and_resistance(summary), "</section>",
        "<section><h2>Events</h2>", _events(summary), "</section>",
        "<section><h2>Engineer's section</h2>", _engineering(summary), "</section>",
        '<section class="plots"><h2>Plots</h2><p class="note">Time axes: seconds from the session start.</p>',
        "".join(embedded_image(path, path.name, caption) for path, caption in plots), "</section>",
    ]
    footer = (f"swingboard-report &middot; summary.json schema {esc(summary['schema'])} version "
              f"{summary['schema_version']} &middot; time 0 = bag log time {summary['time_origin_ns']} ns")
    return page(title, "\n".join(body), footer)
