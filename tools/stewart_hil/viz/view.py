"""The rig's LCM traffic as Foxglove topics: one View serves the live WebSocket server
(`stewart-hil live`, `run --live`) and the MCAP export (`stewart-hil export --mcap`), so a live
run and a recorded one carry the same topics in the same schemas (docs/foxglove.md).

Feed it LCM events (`View.event(channel, data, t_ns)`); it logs to the channels of a Foxglove
SDK context, whose sinks (a WebSocket server, an MCAP writer) encode and send them. Times are
CLOCK_REALTIME [ns]: the LCM log's event times, or the receive time live; CAN frames at their
kernel receive time.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import foxglove
import numpy as np
from foxglove import channels as fch
from foxglove import messages as fm

from stewart_hil.logs import can_codec, canlog
from stewart_hil.logs.report import FAULTS, RUN_STATES
from stewart_hil.paths import import_lcm_types, other_version
from stewart_hil.viz import scene

# Foxglove topics: (schema, what it carries). docs/foxglove.md lists the same.
TOPICS = {
    "/tf": ("foxglove.FrameTransforms", "world -> base, base -> platform, platform_fk, reference"),
    "/scene": ("foxglove.SceneUpdate", "base and platform outlines, legs coloured by force"),
    "/log": ("foxglove.Log", "reactions, run-state changes and fault injections"),
    "/controller/status": ("stewart_hil.ControllerStatus", "controller_status_t + tracking error"),
    "/plant/truth": ("stewart_hil.PlantTruth", "plant_truth_t: true pose, lengths, forces"),
    "/faults/injection": ("stewart_hil.FaultInjection", "fault_injection_t"),
    "/bus/stats": ("stewart_hil.BusStats", "frames per kind and the bridge's drops, per second"),
    "/can/frames": ("stewart_hil.CanFrame", "every frame, with its DBC decoding"),
}
LCM_CHANNELS = ("CONTROLLER_STATUS", "PLANT_TRUTH", "FAULT_INJECTION", canlog.CAN_CHANNEL)
FRAMES = ("world", "base", "platform", "platform_fk", "reference")
BUS_WINDOW_NS = 1_000_000_000  # /bus/stats: one message per second of frame time
LEG_WIDTH_M = 0.015  # the legs' line thickness in the scene [m]
STOP_SIZE_M = 0.02  # an end stop's marker [m]
OUTLINES_PERIOD_NS = 1_000_000_000  # the base's and platform's outlines again after this long
SUPERVISOR_STATES = ("running", "safe hold", "quick stop", "fault")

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

CAN_FRAME_SCHEMA: dict[str, Any] = {
    "title": "stewart_hil.CanFrame",
    "description": "One CAN frame as SocketCAN received it (can_frame_t), with its decoding by "
    "the rig's DBC (can_protocol/stewart.dbc) where the DBC names the frame, else by the "
    "CANopen codec (SDO), else the reason it is not the rig's.",
    "type": "object",
    "properties": {
        "timestamp_ns": {"type": "integer", "description": "kernel receive time, CLOCK_REALTIME"},
        "seq": {"type": "integer", "description": "the bridge's frame number"},
        "id": {"type": "integer", "description": "11- or 29-bit identifier (COB-ID)"},
        "id_hex": {"type": "string"},
        "extended": {"type": "boolean"},
        "rtr": {"type": "boolean"},
        "fd": {"type": "boolean"},
        "brs": {"type": "boolean"},
        "error": {"type": "boolean", "description": "an error frame (id: the error class)"},
        "len": {"type": "integer", "description": "payload length [bytes]"},
        "data": {"type": "array", "items": {"type": "integer"}, "description": "payload bytes"},
        "hex": {"type": "string", "description": "payload, hex"},
        "message": {"type": "string", "description": "DBC message name (TPDO1_3), or sdo / ?"},
        "node": {"type": "integer", "description": "CANopen node id, 0 for broadcast"},
        "signals": {
            "type": "object",
            "description": "decoded fields in the DBC's physical units (position_actual [m], "
            "target_force [per-mille]); an SDO's index, subindex and value; `error` if neither",
        },
    },
}


def _lcm_schema(cls: type, title: str, extra: dict[str, Any] | None = None) -> dict[str, Any]:
    """A JSON Schema for an LCM type (field names and types from the generated class)."""
    props: dict[str, Any] = {}
    sample = cls()
    for name, tname in zip(cls.__slots__, cls.__typenames__, strict=True):
        item = {"type": _SCALAR.get(tname, "object")}
        is_list = isinstance(getattr(sample, name), (list, tuple, bytes))
        props[name] = {"type": "array", "items": item} if is_list else item
    props.update(extra or {})
    return {"title": title, "type": "object", "properties": props}


def plain(m: Any) -> dict[str, Any]:
    """An LCM message as plain JSON values (bytes as lists of ints)."""
    out: dict[str, Any] = {}
    for name in m.__slots__:
        v = getattr(m, name)
        if isinstance(v, bytes):
            v = list(v)
        elif isinstance(v, (list, tuple)):
            v = [plain(x) if hasattr(x, "__slots__") else x for x in v]
        out[name] = v
    return out


def _bits(mask: int, names: tuple[str, ...]) -> list[str]:
    return [n for i, n in enumerate(names) if mask >> i & 1]


def _name(names: tuple[str, ...], i: int) -> str:
    return names[i] if 0 <= i < len(names) else "?"


def _nodes(mask: int) -> list[int]:
    return [n + 1 for n in range(6) if mask >> n & 1]


def _ts(t_ns: int) -> fm.Timestamp:
    return fm.Timestamp(t_ns // 1_000_000_000, t_ns % 1_000_000_000)


def _point(v: Any) -> fm.Point3:
    return fm.Point3(x=float(v[0]), y=float(v[1]), z=float(v[2]))


def _vector(v: Any) -> fm.Vector3:
    return fm.Vector3(x=float(v[0]), y=float(v[1]), z=float(v[2]))


def _colour(rgba: tuple[float, float, float, float]) -> fm.Color:
    return fm.Color(r=rgba[0], g=rgba[1], b=rgba[2], a=rgba[3])


_BASE = _colour((0.55, 0.55, 0.6, 1.0))
_PLATFORM = _colour((0.2, 0.6, 0.9, 1.0))
_STOP = _colour((0.25, 0.25, 0.25, 0.8))
_STOP_PAST = _colour((0.9, 0.1, 0.1, 1.0))
_WHITE = _colour((1.0, 1.0, 1.0, 1.0))
_STOP_SIZE = fm.Vector3(x=STOP_SIZE_M, y=STOP_SIZE_M, z=STOP_SIZE_M)


def _transform(t_ns: int, parent: str, child: str, pose: Any) -> fm.FrameTransform:
    q = scene.quaternion(pose)
    return fm.FrameTransform(
        timestamp=_ts(t_ns),
        parent_frame_id=parent,
        child_frame_id=child,
        translation=_vector(pose),
        rotation=fm.Quaternion(x=q[0], y=q[1], z=q[2], w=q[3]),
    )


@dataclass
class ViewCounts:
    """Messages logged per topic, and LCM events not shown (per channel, with why)."""

    messages: dict[str, int] = field(default_factory=dict)
    skipped: dict[str, int] = field(default_factory=dict)


class View:
    """LCM events in, Foxglove messages out on the channels of `context` (None: the SDK's
    global context). `geometry`: the rig's (scene.geometry()).
    A topic no sink subscribes to (a live server's client, an MCAP writer) is not built."""

    def __init__(
        self,
        geometry: scene.Geometry,
        context: foxglove.Context | None = None,
    ) -> None:
        self.g = geometry
        self.types = import_lcm_types()
        t = self.types
        kw: dict[str, Any] = {"context": context} if context is not None else {}
        self.tf = fch.FrameTransformsChannel("/tf", **kw)
        self.scene = fch.SceneUpdateChannel("/scene", **kw)
        self.log = fch.LogChannel("/log", **kw)
        status_extra = {
            "tracking_error_m": {
                "type": "array",
                "items": {"type": "number"},
                "description": "the reference for this SYNC (the last cycle's leg_length_ref_m) "
                "less the measured length [m]; 0 where there is no last cycle",
            },
            "supervisor": {"type": "string"},
            "run": {"type": "string"},
            "fault_names": {"type": "array", "items": {"type": "string"}},
            "cause_name": {"type": "string"},
        }
        self.status_ch = foxglove.Channel(
            "/controller/status",
            schema=_lcm_schema(
                t.controller_status_t, TOPICS["/controller/status"][0], status_extra
            ),
            **kw,
        )
        self.truth_ch = foxglove.Channel(
            "/plant/truth", schema=_lcm_schema(t.plant_truth_t, TOPICS["/plant/truth"][0]), **kw
        )
        self.fault_ch = foxglove.Channel(
            "/faults/injection",
            schema=_lcm_schema(t.fault_injection_t, TOPICS["/faults/injection"][0]),
            **kw,
        )
        self.bus_ch = foxglove.Channel(
            "/bus/stats",
            schema={
                "title": TOPICS["/bus/stats"][0],
                "type": "object",
                "properties": {
                    "window_s": {"type": "number"},
                    "frames": {"type": "integer"},
                    "frames_per_s": {"type": "number"},
                    "bytes": {"type": "integer", "description": "payload bytes in the window"},
                    "by_message": {"type": "object", "description": "frames per kind"},
                    "error_frames": {"type": "integer"},
                    "kernel_drops": {"type": "integer", "description": "bridge, since its start"},
                    "own_drops": {"type": "integer", "description": "bridge, since its start"},
                    "frames_lost": {"type": "integer", "description": "gaps in its frame numbers"},
                },
            },
            **kw,
        )
        self.can_ch = foxglove.Channel("/can/frames", schema=CAN_FRAME_SCHEMA, **kw)
        self.counts = ViewCounts()
        # LCM channel -> (its type, the handler)
        self._decoders = {
            "CONTROLLER_STATUS": (t.controller_status_t, self.status),
            "PLANT_TRUTH": (t.plant_truth_t, self.truth),
            "FAULT_INJECTION": (t.fault_injection_t, self.fault),
            canlog.CAN_CHANNEL: (t.can_batch_t, self.can_batch),
        }
        self._ref_last: list[float] | None = None
        self._status_last: Any = None
        self._bus = _BusWindow()
        self._can_cache: dict[tuple[int, int], tuple[str, int, Any]] = {}
        # The DBC now, not at the first frame: its parse takes 0.2 s here and 15 s in the TCG
        # guest, during which a live server would fall that far behind the rig.
        can_codec.database()
        self._outlines_ns = -(1 << 62)
        self._base_outline = scene.outline(geometry.b_base_m).tolist()
        self._platform_outline = scene.outline(geometry.a_platform_m).tolist()

    # -- input ---------------------------------------------------------------------------------

    def event(self, channel: str, data: bytes, t_ns: int) -> None:
        """One LCM event: decoded and shown, or counted as skipped."""
        if channel not in self._decoders:
            self._skip(channel)
            return
        cls, handler = self._decoders[channel]
        if other_version(cls, data):
            self._skip(f"{channel} (another version of {cls.__name__})")
            return
        try:
            m = cls.decode(data)
        except ValueError:
            self._skip(f"{channel} (undecodable)")
            return
        handler(m, t_ns)

    def _skip(self, key: str) -> None:
        self.counts.skipped[key] = self.counts.skipped.get(key, 0) + 1

    def _count(self, topic: str) -> None:
        self.counts.messages[topic] = self.counts.messages.get(topic, 0) + 1

    def _text(self, t_ns: int, level: fm.LogLevel, name: str, text: str) -> None:
        if not self.log.has_sinks():
            return
        self.log.log(
            fm.Log(timestamp=_ts(t_ns), level=level, message=text, name=name), log_time=t_ns
        )
        self._count("/log")

    # -- the controller --------------------------------------------------------------------------

    def status(self, m: Any, t_ns: int) -> None:
        """controller_status_t: the FK and reference frames, the plottable status, reactions."""
        ref = self._ref_last
        self._ref_last = list(m.leg_length_ref_m)
        names = {
            "supervisor": _name(SUPERVISOR_STATES, int(m.supervisor_state)),
            "run": _name(RUN_STATES, int(m.run_state)),
            "fault_names": _bits(int(m.faults), FAULTS),
            "cause_name": ", ".join(_bits(int(m.cause), FAULTS)),
        }
        if self.status_ch.has_sinks():
            body = plain(m)
            body["tracking_error_m"] = (
                [r - L for r, L in zip(ref, m.leg_length_m, strict=True)] if ref else [0.0] * 6
            )
            body.update(names)
            self.status_ch.log(body, log_time=t_ns)
            self._count("/controller/status")
        # Before the law first runs the record's poses are zeros (no FK yet, no reference): a
        # pose of all zeros is no pose of the platform (its legs would be longer than its
        # stroke), so such a frame is left out rather than drawn at the base's origin.
        tfs = (
            []
            if not self.tf.has_sinks()
            else [
                _transform(t_ns, "base", child, pose)
                for child, pose in (("platform_fk", m.pose_m_rad), ("reference", m.pose_ref_m_rad))
                if any(pose)
            ]
        )
        if tfs:
            self.tf.log(fm.FrameTransforms(transforms=tfs), log_time=t_ns)
            self._count("/tf")
        self._reactions(m, names, t_ns)
        self._status_last = m

    def _reactions(self, m: Any, names: dict[str, Any], t_ns: int) -> None:
        last = self._status_last
        cyc = int(m.cycle)
        if last is None:
            self._text(t_ns, fm.LogLevel.Info, "controller", f"cycle {cyc}: {names['run']}")
        elif last.run_state != m.run_state:
            was = _name(RUN_STATES, int(last.run_state))
            self._text(
                t_ns, fm.LogLevel.Info, "controller", f"cycle {cyc}: {was} -> {names['run']}"
            )
        if m.cause and (last is None or last.cause != m.cause):
            missing = _nodes(int(m.tpdo_missing))
            detail = f"; TPDO1 missing from nodes {missing}" if missing else ""
            self._text(
                t_ns,
                fm.LogLevel.Warning
                if m.run_state != RUN_STATES.index("failed")
                else fm.LogLevel.Error,
                "supervisor",
                f"cycle {cyc}: reaction: {names['cause_name']} -> {names['supervisor']} "
                f"(faults: {', '.join(names['fault_names']) or 'none'}){detail}",
            )

    # -- the plant -------------------------------------------------------------------------------

    def truth(self, m: Any, t_ns: int) -> None:
        """plant_truth_t: world -> base -> platform, the scene, the plottable truth."""
        if self.truth_ch.has_sinks():
            self.truth_ch.log(plain(m), log_time=t_ns)
            self._count("/plant/truth")
        pose = list(m.pose_m_rad)
        if self.tf.has_sinks():
            tfs = [
                _transform(t_ns, "world", "base", [0.0] * 6),
                _transform(t_ns, "base", "platform", pose),
            ]
            self.tf.log(fm.FrameTransforms(transforms=tfs), log_time=t_ns)
            self._count("/tf")
        if not self.scene.has_sinks():
            return
        # The outlines again once a second: a viewer that connects later gets them too.
        outlines = not 0 <= t_ns - self._outlines_ns < OUTLINES_PERIOD_NS
        if outlines:
            self._outlines_ns = t_ns
        update = self.scene_update(pose, list(m.force_applied_n), t_ns, outlines)
        self.scene.log(update, log_time=t_ns)
        self._count("/scene")

    def scene_update(
        self, pose: list[float], force_n: list[float], t_ns: int, outlines: bool = True
    ) -> fm.SceneUpdate:
        """The scene at `pose`: per leg a line B_i -> A_i coloured by its applied force [N],
        labelled with it, and its two mechanical end stops on its axis (red once the leg is past
        its soft limit on that side), in frame base; with `outlines`, also the base's outline
        (frame base) and the platform's (frame platform), which never change shape."""
        g = self.g
        b, a = scene.leg_points(g, pose)
        d = a - b
        length = np.sqrt((d * d).sum(axis=1))
        u = d / length[:, None]
        lo, hi = g.end_stops_m
        stops = np.stack([b + u * lo[:, None], b + u * hi[:, None]], axis=1).tolist()
        past = np.stack([length < g.min_length_m, length > g.max_length_m], axis=1).tolist()
        bl, al, mid = b.tolist(), a.tolist(), (0.5 * (a + b)).tolist()
        ts = _ts(t_ns)
        lines, spheres, texts = [], [], []
        for i in range(6):
            lines.append(
                fm.LinePrimitive(
                    type=fm.LinePrimitiveLineType.LineList,
                    thickness=LEG_WIDTH_M,
                    points=[_point(bl[i]), _point(al[i])],
                    color=_colour(scene.force_colour(force_n[i], g.max_force_n)),
                )
            )
            for j in range(2):
                spheres.append(
                    fm.SpherePrimitive(
                        pose=fm.Pose(position=_vector(stops[i][j])),
                        size=_STOP_SIZE,
                        color=_STOP_PAST if past[i][j] else _STOP,
                    )
                )
            texts.append(
                fm.TextPrimitive(
                    pose=fm.Pose(position=_vector(mid[i])),
                    billboard=True,
                    font_size=12.0,
                    scale_invariant=True,
                    text=f"{i + 1}: {force_n[i]:.0f} N",
                    color=_WHITE,
                )
            )
        entities = [
            fm.SceneEntity(
                timestamp=ts, frame_id="base", id="legs", lines=lines, spheres=spheres, texts=texts
            )
        ]
        if outlines:
            for frame, points, colour in (
                ("base", self._base_outline, _BASE),
                ("platform", self._platform_outline, _PLATFORM),
            ):
                line = fm.LinePrimitive(
                    type=fm.LinePrimitiveLineType.LineStrip,
                    thickness=0.01,
                    points=[_point(p) for p in points],
                    color=colour,
                )
                entity = fm.SceneEntity(timestamp=ts, frame_id=frame, id=frame, lines=[line])
                entities.append(entity)
        return fm.SceneUpdate(entities=entities)

    # -- faults and the bus ----------------------------------------------------------------------

    def fault(self, m: Any, t_ns: int) -> None:
        """fault_injection_t: the plottable record and a Log line."""
        if self.fault_ch.has_sinks():
            self.fault_ch.log(plain(m), log_time=t_ns)
            self._count("/faults/injection")
        to = "controller -> plant" if m.to_plant else "plant -> controller"
        name = f" {m.name!r}" if m.name else ""
        self._text(
            t_ns,
            fm.LogLevel.Warning,
            "faultbridge",
            f"SYNC {m.sync}: rule {m.rule}{name}: {m.action} 0x{m.cob_id:03x} ({to})",
        )

    def can_batch(self, batch: Any, t_ns: int) -> None:
        """can_batch_t: each frame on /can/frames at its kernel time; /bus/stats each second."""
        frames, stats = self.can_ch.has_sinks(), self.bus_ch.has_sinks()
        if not frames and not stats:
            return
        for fr in batch.frames:
            ts = int(fr.kernel_timestamp_ns) or t_ns
            for stats_t, window in self._bus.advance(ts):
                self.bus_ch.log(window, log_time=stats_t)
                self._count("/bus/stats")
            fl, data = int(fr.flags), bytes(fr.data)
            name, node, msg = self._dbc(int(fr.id), fl, len(data))
            kind = name or canlog.decode_frame(int(fr.id), fl, data)[0]
            self._bus.add(ts, int(fr.seq), len(data), bool(fl & canlog.FLAG_ERR), kind, batch)
            if frames:
                self.can_ch.log(self.frame(fr, ts), log_time=ts)
                self._count("/can/frames")

    def flush(self) -> None:
        """Logs the last, partial /bus/stats window (at the end of a log or a live run)."""
        stats = self._bus.close()
        if stats:
            self.bus_ch.log(stats[1], log_time=stats[0])
            self._count("/bus/stats")

    def frame(self, fr: Any, ts: int) -> dict[str, Any]:
        """One can_frame_t as /can/frames' message."""
        data = bytes(fr.data)
        fl = int(fr.flags)
        cob = int(fr.id)
        message, node, signals = self._decode(cob, fl, data)
        return {
            "timestamp_ns": ts,
            "seq": int(fr.seq),
            "id": cob,
            "id_hex": f"0x{cob:03x}",
            "extended": bool(fl & canlog.FLAG_EXT),
            "rtr": bool(fl & canlog.FLAG_RTR),
            "fd": bool(fl & canlog.FLAG_FD),
            "brs": bool(fl & canlog.FLAG_BRS),
            "error": bool(fl & canlog.FLAG_ERR),
            "len": int(fr.len),
            "data": list(data),
            "hex": data.hex(),
            "message": message,
            "node": node,
            "signals": signals,
        }

    def _dbc(self, cob: int, fl: int, n: int) -> tuple[str, int, Any]:
        """The DBC's message for a frame of `n` bytes: (name, node, message), ("", 0, None) where
        the DBC has none of that identifier and length (or the frame is RTR, extended, error)."""
        if fl & (canlog.FLAG_ERR | canlog.FLAG_EXT | canlog.FLAG_RTR):
            return "", 0, None
        key = (cob, n)
        if key not in self._can_cache:
            try:
                m = can_codec.database().get_message_by_frame_id(cob)
            except KeyError:
                m = None
            if m is None or m.length != n:
                self._can_cache[key] = ("", 0, None)
            else:
                node = int(m.name.rsplit("_", 1)[1]) if "_" in m.name else 0
                self._can_cache[key] = (m.name, node, m)
        return self._can_cache[key]

    def _decode(self, cob: int, fl: int, data: bytes) -> tuple[str, int, dict[str, Any]]:
        name, node, msg = self._dbc(cob, fl, len(data))
        if msg is not None:
            try:
                sig = msg.decode(data, decode_choices=False)
                return name, node, {k: float(v) for k, v in sig.items()}
            except Exception as e:  # noqa: BLE001 - cantools raises several kinds
                return name, node, {"error": str(e)}
        kind, fields = canlog.decode_frame(cob, fl, data)
        fields = {k: v for k, v in fields.items() if isinstance(v, (int, float, str))}
        return kind, int(fields.get("node", 0) or 0), fields


@dataclass
class _BusWindow:
    """/bus/stats: the frames of each second of frame time."""

    start_ns: int = -1
    frames: int = 0
    nbytes: int = 0
    errors: int = 0
    by_message: dict[str, int] = field(default_factory=dict)
    kernel_drops: int = 0
    own_drops: int = 0
    last_seq: int = -1
    lost: int = 0
    last_ns: int = -1

    def advance(self, ts: int) -> list[tuple[int, dict[str, Any]]]:
        """The windows that end before `ts`, as (time, message); starts the one holding it."""
        out: list[tuple[int, dict[str, Any]]] = []
        if self.start_ns < 0:
            self.start_ns = ts
            return out
        while ts >= self.start_ns + BUS_WINDOW_NS:
            end = self.start_ns + BUS_WINDOW_NS
            out.append((end, self._message(BUS_WINDOW_NS / 1e9)))
            self._reset(end)
        return out

    def add(self, ts: int, seq: int, nbytes: int, error: bool, message: str, batch: Any) -> None:
        """One frame: its time, the bridge's number, payload length, error flag, message name
        (as /can/frames has it: TPDO1_3, sdo, ?), and the batch it came in."""
        self.last_ns = max(self.last_ns, ts)
        self.frames += 1
        self.nbytes += nbytes
        self.errors += int(error)
        kind = message.split("_")[0] if message else "?"
        self.by_message[kind] = self.by_message.get(kind, 0) + 1
        self.kernel_drops = int(batch.kernel_drops)
        self.own_drops = int(batch.own_drops)
        if self.last_seq >= 0 and seq > self.last_seq + 1:
            self.lost += seq - self.last_seq - 1
        self.last_seq = max(self.last_seq, seq)

    def close(self) -> tuple[int, dict[str, Any]] | None:
        """The last window, up to its last frame, if it has any."""
        if self.start_ns < 0 or self.frames == 0:
            return None
        return self.last_ns, self._message(max(self.last_ns - self.start_ns, 1) / 1e9)

    def _message(self, window_s: float) -> dict[str, Any]:
        return {
            "window_s": window_s,
            "frames": self.frames,
            "frames_per_s": self.frames / window_s,
            "bytes": self.nbytes,
            "by_message": dict(sorted(self.by_message.items())),
            "error_frames": self.errors,
            "kernel_drops": self.kernel_drops,
            "own_drops": self.own_drops,
            "frames_lost": self.lost,
        }

    def _reset(self, start: int) -> None:
        self.start_ns = start
        self.frames = self.nbytes = self.errors = 0
        self.by_message = {}
