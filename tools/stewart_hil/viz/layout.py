"""The Foxglove layout for the rig's topics (stewart_hil.viz.view), built with the SDK's layout
API: `python -m stewart_hil.viz.layout > tools/stewart_hil/viz/stewart-hil.layout.json` writes
the shipped file (tests/python/test_foxglove.py checks that it is this module's output).

One layout for a live run (`stewart-hil live`, `run --live`) and a recorded one (an MCAP from
`stewart-hil export --mcap`): the same topics, message paths and frames.
"""

from __future__ import annotations

import json
import re
import sys
from pathlib import Path

LAYOUT_FILE = Path(__file__).with_name("stewart-hil.layout.json")


def _leg_series(fl: object, path: str, label: str) -> list:
    return [fl.PlotSeries(value=f"{path}[{i}]", label=f"{label} {i + 1}") for i in range(6)]


def layout() -> dict:
    """The layout as a JSON object: the 3D scene, tracking error and forces per leg, the
    supervisor's and run's states, the reactions and faults, the bus."""
    import foxglove.layouts as fl

    three_d = fl.ThreeDeePanel(
        title="platform (plant truth), FK and reference frames",
        config=fl.ThreeDeeConfig(
            follow_tf="base",
            camera_state=fl.ThreeDeeCameraState(
                distance=2.2, perspective=True, phi=60.0, theta_offset=45.0, target=(0.0, 0.0, 0.3)
            ),
        ),
    )
    tracking = fl.PlotPanel(
        title="tracking error [m]: reference for this SYNC - measured",
        config=fl.PlotConfig(paths=_leg_series(fl, "/controller/status.tracking_error_m", "leg")),
    )
    lengths = fl.PlotPanel(
        title="leg 1 length [m]: measured, reference, predicted, true",
        config=fl.PlotConfig(
            paths=[
                fl.PlotSeries(value="/controller/status.leg_length_m[0]", label="measured"),
                fl.PlotSeries(value="/controller/status.leg_length_ref_m[0]", label="reference"),
                fl.PlotSeries(value="/controller/status.leg_length_pred_m[0]", label="predicted"),
                fl.PlotSeries(value="/plant/truth.leg_length_m[0]", label="true"),
            ]
        ),
    )
    forces = fl.PlotPanel(
        title="force [N]: commanded per leg",
        config=fl.PlotConfig(paths=_leg_series(fl, "/controller/status.force_cmd_n", "leg")),
    )
    states = fl.StateTransitionsPanel(
        title="states",
        config=fl.StateTransitionsConfig(
            paths=[
                fl.StateTransitionsSeries(value="/controller/status.run", label="run"),
                fl.StateTransitionsSeries(
                    value="/controller/status.supervisor", label="supervisor"
                ),
            ]
        ),
    )
    log = fl.LogPanel(
        title="reactions and fault injections", config=fl.LogConfig(topic_to_render="/log")
    )
    bus = fl.RawMessagesPanel(
        title="bus, per second", config=fl.RawMessagesConfig(topic_path="/bus/stats")
    )
    plots = fl.SplitContainer(
        direction="column",
        items=[
            fl.SplitItem(content=tracking),
            fl.SplitItem(content=lengths),
            fl.SplitItem(content=forces),
            fl.SplitItem(proportion=0.6, content=states),
        ],
    )
    side = fl.SplitContainer(
        direction="column",
        items=[fl.SplitItem(proportion=2, content=three_d), fl.SplitItem(content=log)],
    )
    right = fl.SplitContainer(
        direction="column",
        items=[fl.SplitItem(proportion=3, content=plots), fl.SplitItem(content=bus)],
    )
    root = fl.Layout(
        content=fl.SplitContainer(
            direction="row",
            items=[fl.SplitItem(proportion=1.2, content=side), fl.SplitItem(content=right)],
        )
    )
    return json.loads(root.to_json())


def message_paths(text: str) -> set[str]:
    """The message paths a layout's text names ("/controller/status.leg_length_m", "/log"),
    indices dropped."""
    return set(re.findall(r'"(/[a-z/_]+(?:\.[a-z_]+)?)(?:\[\d+\])?"', text))


def topics() -> set[str]:
    """The topics a Foxglove window with this layout subscribes to: those its panels' paths
    name, and /tf and /scene, which its 3D panel draws."""
    return {p.partition(".")[0] for p in message_paths(text())} | {"/tf", "/scene"}


def text() -> str:
    """The layout file's text."""
    return json.dumps(layout(), indent=1) + "\n"


if __name__ == "__main__":
    sys.stdout.write(text())
