"""`stewart-hil export LOG --mcap FILE`: a rig's LCM log as an MCAP file for Foxglove, in the
topics and schemas of the live view (stewart_hil.viz.view, docs/foxglove.md).

Every event goes through the same View as `stewart-hil live` uses, logged at the event's time
(lcm-logger's receive time, CLOCK_REALTIME); a CAN_RAW batch's frames at their kernel receive
times. The Foxglove SDK writes the file: its well-known schemas (FrameTransforms, SceneUpdate,
Log) in protobuf, the rig's own as JSON with a JSON Schema.
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

from stewart_hil.logs.report import LogError

if TYPE_CHECKING:  # the view needs the [foxglove] extra, which export_mcap checks for first
    from stewart_hil.viz.view import ViewCounts


class McapExportError(LogError):
    """The log cannot be exported (not readable, no known channel, the file not writable)."""


def export_mcap(log: Path, out: Path, rig_file: Path | None = None) -> ViewCounts:
    """Writes `log` as MCAP to `out` (replacing it); the messages per topic and what was
    skipped. `rig_file`: the rig whose geometry the scene draws (default config/rig.toml)."""
    import lcm

    from stewart_hil.paths import require

    foxglove = require("foxglove", "foxglove")
    from stewart_hil.viz import scene
    from stewart_hil.viz.view import LCM_CHANNELS, View

    if not log.is_file():
        raise McapExportError(f"{log}: no such log file")
    try:
        src = lcm.EventLog(str(log), "r")
    except (OSError, ValueError) as e:
        raise McapExportError(f"{log}: not an LCM log ({e})") from e
    ctx = foxglove.Context()
    view = View(scene.geometry(rig_file), ctx)
    out.parent.mkdir(parents=True, exist_ok=True)
    try:
        writer = foxglove.open_mcap(out, allow_overwrite=True, context=ctx)
    except Exception as e:  # noqa: BLE001 - the SDK raises its own error kinds for I/O
        src.close()
        raise McapExportError(f"{out}: cannot write ({e})") from e
    try:
        for ev in src:
            view.event(ev.channel, ev.data, int(ev.timestamp) * 1000)
        view.flush()
    finally:
        src.close()
        writer.close()
    if not view.counts.messages:
        out.unlink(missing_ok=True)
        raise McapExportError(f"{log}: none of the channels {', '.join(LCM_CHANNELS)}")
    return view.counts
