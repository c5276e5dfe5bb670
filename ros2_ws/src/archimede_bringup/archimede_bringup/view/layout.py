"""The Foxglove layout shipped with the view, built with foxglove-sdk's layout types.

The file `config/foxglove-layout.json` is this module's output (`python -m
archimede_bringup.view.layout > config/foxglove-layout.json`; a test keeps them equal). Plot
series index /view/joint_states by the robot model's joint order, so they are computed here,
never typed by hand.

3D: the rover from /robot_description posed by /tf (the odometry's rover) and its ground-truth
twin (frame prefix ground_truth/, half transparent, in simulation), the odometry path against
the ground-truth path, in the odom frame. Plots: steer angles and rates, wheel rates, bogie and
leg joints, roll and pitch.
"""

from __future__ import annotations

import sys

import foxglove.layouts as fl

from archimede_bringup.view.state import GROUND_TRUTH_PREFIX, TOPICS
from archimede_description import DRIVE_JOINTS, STEER_JOINTS, WHEELS
from archimede_description.names import BOGIE_JOINT, FRAME_BASE, FRAME_ODOM, PASSIVE_JOINTS

COLOURS = {"fl": "#1f77b4", "fr": "#ff7f0e", "rl": "#2ca02c", "rr": "#d62728"}


def _joint_order() -> tuple[str, ...]:
    from archimede_description import load_rover
    from archimede_description.robot import robot_model

    return tuple(j.name for j in robot_model(load_rover()).movable())


def _series(field: str, joints, order, labels=None) -> list:
    out = []
    for k, joint in enumerate(joints):
        label = labels[k] if labels else joint
        wheel = joint.rsplit("_", 1)[-1] if joint.rsplit("_", 1)[-1] in COLOURS else None
        out.append(fl.PlotSeries(value=f"{TOPICS['joints']}.{field}[{order.index(joint)}]", label=label,
                                 color=COLOURS.get(wheel) if wheel else None, enabled=True))
    return out


def _plot(title: str, paths: list) -> fl.PlotPanel:
    return fl.PlotPanel(title=title, config=fl.PlotConfig(paths=paths, show_legend=True,
                                                          legend_display="top"))


def _three_d() -> fl.ThreeDeePanel:
    urdf = dict(source_type="topic", topic=TOPICS["description"], control_mode="transforms")
    return fl.ThreeDeePanel(title="rover", config=fl.ThreeDeeConfig(
        fixed_frame=FRAME_ODOM, follow_tf=FRAME_BASE, follow_mode="follow-position",
        layers={
            "grid": fl.BaseRendererGridLayerSettings(layer_id="foxglove.Grid", frame_id=FRAME_ODOM,
                                                     instance_id="grid", size=10.0, divisions=20.0),
            "rover": fl.BaseRendererUrdfLayerSettings(layer_id="foxglove.Urdf", instance_id="rover",
                                                      label="rover (odometry)", **urdf),
            "truth": fl.BaseRendererUrdfLayerSettings(layer_id="foxglove.Urdf", instance_id="truth",
                                                      label="rover (ground truth)", opacity=0.4,
                                                      frame_prefix=GROUND_TRUTH_PREFIX, **urdf),
        },
        topics={
            TOPICS["odom_path"]: fl.BaseRendererPosesTopicSettings(visible=True, type="line",
                                                                   line_width=0.01, gradient=("#1f77b4",
                                                                                              "#1f77b4")),
            TOPICS["ground_truth_path"]: fl.BaseRendererPosesTopicSettings(
                visible=True, type="line", line_width=0.01, gradient=("#2ca02c", "#2ca02c")),
        },
    ))


def build() -> fl.Layout:
    order = _joint_order()
    legs = [j for j in PASSIVE_JOINTS if j != BOGIE_JOINT]
    attitude = [fl.PlotSeries(value=f"{TOPICS['attitude']}.vector.x", label="roll", enabled=True),
                fl.PlotSeries(value=f"{TOPICS['attitude']}.vector.y", label="pitch", enabled=True)]
    steering = fl.SplitContainer(direction="column", items=[
        fl.SplitItem(content=_plot("steer angle [rad]", _series("position", STEER_JOINTS, order, WHEELS))),
        fl.SplitItem(content=_plot("steer rate [rad/s]", _series("velocity", STEER_JOINTS, order, WHEELS))),
        fl.SplitItem(content=_plot("wheel rate [rad/s]", _series("velocity", DRIVE_JOINTS, order, WHEELS))),
    ])
    suspension = fl.SplitContainer(direction="column", items=[
        fl.SplitItem(content=_plot("bogie phi [rad]", _series("position", (BOGIE_JOINT,), order))),
        fl.SplitItem(content=_plot("leg S-structure joints [rad]", _series("position", legs, order))),
        fl.SplitItem(content=_plot("roll and pitch [rad]", attitude)),
    ])
    tabs = fl.TabContainer(tabs=[fl.TabItem(title="steering", content=steering),
                                 fl.TabItem(title="suspension", content=suspension)])
    return fl.Layout(content=fl.SplitContainer(direction="row", items=[
        fl.SplitItem(proportion=3, content=_three_d()),
        fl.SplitItem(proportion=2, content=tabs),
    ]))


def layout_json() -> str:
    import json

    return json.dumps(json.loads(build().to_json()), indent=2, sort_keys=True) + "\n"


def topics_used(text: str) -> set[str]:
    """Every topic a layout's text names (the 3D panel's topics and sources, plot paths)."""
    import json

    found: set[str] = set()

    def walk(node) -> None:
        if isinstance(node, dict):
            for key, value in node.items():
                if key == "topics" and isinstance(value, dict):
                    found.update(value)
                elif key == "topic" and isinstance(value, str):
                    found.add(value)
                elif key == "value" and isinstance(value, str) and value.startswith("/"):
                    found.add(value.split(".", 1)[0])
                walk(value)
        elif isinstance(node, list):
            for item in node:
                walk(item)

    walk(json.loads(text))
    return found


if __name__ == "__main__":
    sys.stdout.write(layout_json())
