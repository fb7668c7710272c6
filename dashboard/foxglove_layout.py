"""The Foxglove layout for the chamber procedures (`dashboard/foxglove-layout.json`), built here so its topic names
come from the same key scheme the live server and the recorder use.

Panel configurations are the Foxglove SDK's typed layout model (`foxglove.layouts`), so their keys are the app's;
the file is the app's import format (`configById` and a binary `layout` tree, as Foxglove's "Import from file..."
and Lichtblick's read it). Regenerate after a change of the panels:

    python -m dashboard.foxglove_layout > dashboard/foxglove-layout.json   # --rig RIG for another rig's keys
"""

from __future__ import annotations

import argparse
import json
from typing import Any

import foxglove.layouts as fl

from bridge.keys import DEFAULT_RIG, PREFIX, Keys

Node = dict[str, Any] | str


def _config(model: Any) -> dict[str, Any]:
    return json.loads(model.to_json())


def _path(topic: str, field: str) -> str:
    """A message path; the testbed's topics have no leading slash, so the topic is quoted."""
    return f'"{topic}".{field}'


def _split(direction: str, nodes: list[Node]) -> Node:
    """Equal shares for `nodes` as the nested two-way splits of the import format."""
    if len(nodes) == 1:
        return nodes[0]
    return {"first": nodes[0], "second": _split(direction, nodes[1:]), "direction": direction,
            "splitPercentage": round(100.0 / len(nodes), 1)}


def topics(rig: str = DEFAULT_RIG) -> dict[str, str]:
    """The topics the layout shows, by role."""
    k = Keys(rig)
    views = f"{PREFIX}/{rig}/foxglove"  # where bridge.foxglove_views.view_on puts the views
    return {"truth_tf": f"{views}/tf/truth", "estimate_tf": f"{views}/tf/estimate", "error": f"{views}/error",
            "image": f"{views}/image/vision", "log": f"{views}/log", "truth": k.truth(), "thrusters": k.thrusters}


def layout(rig: str = DEFAULT_RIG, thrusters: int = 2) -> dict[str, Any]:
    """3D view of truth and estimate, attitude, attitude error, rate error and thruster plots, camera, event log."""
    t = topics(rig)
    yaw = "rotation.@rpy.yaw.@degrees"

    def plot(title: str, series: list[fl.PlotSeries]) -> dict[str, Any]:
        return _config(fl.PlotConfig(paths=series, show_legend=True, legend_display="top", is_synced=True,
                                     x_axis_val="timestamp", following_view_width=60.0, y_axis_label=title))

    config_by_id = {
        "3D!tsat": _config(fl.ThreeDeeConfig(
            follow_tf="lab",
            scene=fl.BaseRendererSceneSettings(transforms=fl.BaseRendererTransforms(
                show_label=True, axis_size=0.15, line_width=2.0)),
            camera_state=fl.ThreeDeeCameraState(distance=0.8, perspective=True, phi=55.0, theta_offset=30.0,
                                                target=(0.0, 0.0, 0.0), target_offset=(0.0, 0.0, 0.0),
                                                target_orientation=(0.0, 0.0, 0.0, 1.0), fovy=45.0,
                                                near=0.01, far=100.0))),
        "Image!camera": _config(fl.ImageConfig(image_mode=fl.ImageModeConfig(image_topic=t["image"]))),
        "Plot!attitude": plot("angle (deg)", [
            fl.PlotSeries(value=_path(t["truth_tf"], yaw), label="truth", enabled=True),
            fl.PlotSeries(value=_path(t["estimate_tf"], yaw), label="estimate", enabled=True)]),
        "Plot!attitude_error": plot("attitude error (deg)", [
            fl.PlotSeries(value=_path(t["error"], "attitude_deg"), label="estimate - truth", enabled=True)]),
        "Plot!rate_error": plot("rate error (deg/s)", [
            fl.PlotSeries(value=_path(t["error"], "rate_deg_s"), label="estimate - truth", enabled=True)]),
        "Plot!thrusters": plot("thrust (fraction of full)", [
            fl.PlotSeries(value=_path(t["thrusters"], f"{kind}[{i}]"), label=f"{kind} {i}", enabled=True,
                          line_style="dashed" if kind == "commanded" else "solid")
            for i in range(thrusters) for kind in ("commanded", "actual")]),
        "RosOut!events": _config(fl.LogConfig(topic_to_render=t["log"], min_log_level=1.0, search_terms=[])),
    }
    left = _split("column", ["3D!tsat", "Image!camera"])
    right = _split("column", ["Plot!attitude", "Plot!attitude_error", "Plot!rate_error", "Plot!thrusters",
                              "RosOut!events"])
    return {"configById": config_by_id, "globalVariables": {}, "userNodes": {}, "playbackConfig": {"speed": 1.0},
            "layout": {"first": left, "second": right, "direction": "row", "splitPercentage": 45.0}}


def main() -> None:
    parser = argparse.ArgumentParser(description="print the Foxglove layout of the chamber procedures")
    parser.add_argument("--rig", default=DEFAULT_RIG, help=f"rig id of the topics (default {DEFAULT_RIG})")
    parser.add_argument("--thrusters", type=int, default=2, help="thrusters to plot (default 2)")
    args = parser.parse_args()
    print(json.dumps(layout(args.rig, args.thrusters), indent=2))


if __name__ == "__main__":
    main()
