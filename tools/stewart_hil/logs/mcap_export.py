"""`stewart-hil export LOG --mcap FILE`: a rig's LCM log as an MCAP file, for Foxglove and the
other tools that read MCAP.

Every LCM message becomes one MCAP message with a JSON Schema made from its LCM type (field
names and types from the generated classes' __slots__ and __typenames__), JSON-encoded, logged at
its event time (lcm-logger's receive time, CLOCK_REALTIME). A CAN_RAW batch is split into its
frames: one message per frame on topic /can/frames, logged at the frame's kernel receive time
(CLOCK_REALTIME too), so a viewer sees the bus frame by frame on the same time axis.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from stewart_hil.logs import canlog
from stewart_hil.logs.report import LogError
from stewart_hil.paths import import_lcm_types, other_version

# LCM channel -> (MCAP topic, LCM type name)
TOPICS = {
    "CONTROLLER_STATUS": ("/controller/status", "controller_status_t"),
    "PLANT_TRUTH": ("/plant/truth", "plant_truth_t"),
    "FAULT_INJECTION": ("/faults/injection", "fault_injection_t"),
    canlog.CAN_CHANNEL: ("/can/frames", "can_frame_t"),
}
_SCALAR = {
    "int8_t": "integer",
    "int16_t": "integer",
    "int32_t": "integer",
    "int64_t": "integer",
    "byte": "integer",
    "float": "number",
    "double": "number",
    "boolean": "boolean",
    "string": "string",
}


class McapExportError(LogError):
    """The log cannot be exported (not readable, no known channel)."""


def _schema(cls: type) -> dict:
    """A JSON Schema for an LCM type: arrays where the field's value is a list."""
    props: dict[str, Any] = {}
    sample = cls()
    for name, tname in zip(cls.__slots__, cls.__typenames__, strict=True):
        item = {"type": _SCALAR.get(tname, "object")}
        is_list = isinstance(getattr(sample, name), (list, tuple, bytes))
        props[name] = {"type": "array", "items": item} if is_list else item
    return {"title": f"stewart_lcm.{cls.__name__}", "type": "object", "properties": props}


def _plain(m: Any) -> dict:
    """An LCM message as plain JSON values."""
    out = {}
    for name in m.__slots__:
        v = getattr(m, name)
        if isinstance(v, bytes):
            v = list(v)
        elif isinstance(v, (list, tuple)):
            v = [_plain(x) if hasattr(x, "__slots__") else x for x in v]
        out[name] = v
    return out


@dataclass
class ExportCounts:
    """What went into the MCAP file, per topic, and what the log had that was not exported."""

    messages: dict[str, int] = field(default_factory=dict)
    skipped_channels: dict[str, int] = field(default_factory=dict)


def export_mcap(log: Path, out: Path) -> ExportCounts:
    """Writes `log` as MCAP to `out`; returns the message count per topic."""
    import lcm
    from mcap.writer import Writer

    if not log.is_file():
        raise McapExportError(f"{log}: no such log file")
    types = import_lcm_types()
    try:
        src = lcm.EventLog(str(log), "r")
    except (OSError, ValueError) as e:
        raise McapExportError(f"{log}: not an LCM log ({e})") from e
    counts = ExportCounts()
    out.parent.mkdir(parents=True, exist_ok=True)
    with out.open("wb") as fh:
        w = Writer(fh)
        w.start(profile="", library="stewart-hil")
        channels: dict[str, int] = {}

        def channel(topic: str, tname: str) -> int:
            if topic not in channels:
                cls = getattr(types, tname)
                sid = w.register_schema(
                    name=f"stewart_lcm.{tname}",
                    encoding="jsonschema",
                    data=json.dumps(_schema(cls)).encode(),
                )
                channels[topic] = w.register_channel(
                    topic=topic, message_encoding="json", schema_id=sid
                )
            return channels[topic]

        def add(topic: str, tname: str, t_ns: int, body: dict) -> None:
            w.add_message(
                channel_id=channel(topic, tname),
                log_time=t_ns,
                publish_time=t_ns,
                data=json.dumps(body).encode(),
            )
            counts.messages[topic] = counts.messages.get(topic, 0) + 1

        try:
            for ev in src:
                if ev.channel not in TOPICS:
                    counts.skipped_channels[ev.channel] = (
                        counts.skipped_channels.get(ev.channel, 0) + 1
                    )
                    continue
                topic, tname = TOPICS[ev.channel]
                # The event's own type: CAN_RAW carries batches of the topic's frames.
                ename = "can_batch_t" if ev.channel == canlog.CAN_CHANNEL else tname
                if other_version(getattr(types, ename), ev.data):
                    key = f"{ev.channel} (another version of {ename})"
                    counts.skipped_channels[key] = counts.skipped_channels.get(key, 0) + 1
                    continue
                t_ns = int(ev.timestamp) * 1000
                if ev.channel == canlog.CAN_CHANNEL:
                    batch = types.can_batch_t.decode(ev.data)
                    for fr in batch.frames:
                        add(topic, tname, int(fr.kernel_timestamp_ns) or t_ns, _plain(fr))
                else:
                    m = getattr(types, tname).decode(ev.data)
                    add(topic, tname, t_ns, _plain(m))
        finally:
            src.close()
            w.finish()
    if not counts.messages:
        raise McapExportError(f"{log}: none of the channels {', '.join(TOPICS)}")
    return counts
