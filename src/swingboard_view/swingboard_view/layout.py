"""The Foxglove layout of the bed (description/foxglove/swingboard.json), built with foxglove.layouts.

3D linkage (the URDF from ``/robot_description`` moved by ``/tf``), board angle against its
setpoint, the controller's torque breakdown, the safety level over time and the session status.
The same layout opens a recorded bag (runs/<session>/*.mcap): the recorder keeps every topic it
reads, ``/tf`` and ``/robot_description`` included. Regenerate the shipped file with
``python -m swingboard_view.layout --out src/swingboard_view/description/foxglove/swingboard.json``.
"""
from __future__ import annotations

import argparse
import json
import sys

from swingboard_common import names


def layout():
    """The layout as a ``foxglove.layouts.Layout``."""
    import foxglove.layouts as fl

    three_d = fl.ThreeDeePanel(title="linkage", config=fl.ThreeDeeConfig(
        follow_tf="world",
        layers={"grid": fl.BaseRendererGridLayerSettings(),
                "urdf": fl.BaseRendererUrdfLayerSettings(source_type="topic", topic="/robot_description")}))
    angle = fl.PlotPanel(title="board angle vs setpoint, rad", config=fl.PlotConfig(paths=[
        fl.PlotSeries(value=f"{names.BOARD_STATE}.board_angle", label="measured", timestamp_method="headerStamp"),
        fl.PlotSeries(value=f"{names.SETPOINT}.board_angle", label="setpoint", timestamp_method="headerStamp"),
    ], time_window_mode="sliding", following_view_width=30.0))
    parts = ["inertial", "gravity", "damping", "friction", "coulomb", "spring", "proportional", "integral",
             "derivative"]
    torque = fl.PlotPanel(title="torque breakdown at the crank, N*m", config=fl.PlotConfig(paths=[
        fl.PlotSeries(value=f"{names.TORQUE_COMMAND}.torque", label="command (total)", timestamp_method="headerStamp"),
        *[fl.PlotSeries(value=f"{names.CONTROLLER_STATE}.{part}_torque", label=part, timestamp_method="headerStamp")
          for part in parts],
        fl.PlotSeries(value=f"{names.BOARD_STATE}.measured_torque", label="measured", timestamp_method="headerStamp"),
    ], time_window_mode="sliding", following_view_width=30.0))
    safety = fl.StateTransitionsPanel(title="safety level (0 OK, 1 WARN, 2 STOP) and session state",
                                      config=fl.StateTransitionsConfig(paths=[
                                          fl.StateTransitionsSeries(value=f"{names.SAFETY_STATUS}.level",
                                                                    label="safety level"),
                                          fl.StateTransitionsSeries(value=f"{names.SESSION_STATUS}.state_name",
                                                                    label="session"),
                                      ]))
    status = fl.RawMessagesPanel(title="safety status", config=fl.RawMessagesConfig(topic_path=names.SAFETY_STATUS))
    return fl.Layout(content=fl.SplitContainer(direction="row", items=[
        fl.SplitItem(proportion=1, content=three_d),
        fl.SplitItem(proportion=1, content=fl.SplitContainer(direction="column", items=[
            fl.SplitItem(content=angle), fl.SplitItem(content=torque), fl.SplitItem(content=safety),
            fl.SplitItem(content=status)])),
    ]))


def layout_json() -> str:
    """The layout file's text (indented JSON, one trailing newline)."""
    return json.dumps(json.loads(layout().to_json()), indent=2, sort_keys=True) + "\n"


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="python -m swingboard_view.layout", description=__doc__.split("\n\n")[0])
    parser.add_argument("--out", help="file to write (default: stdout)")
    args = parser.parse_args(argv)
    text = layout_json()
    if args.out:
        with open(args.out, "w") as stream:
            stream.write(text)
    else:
        sys.stdout.write(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
