"""Python codec of the rig's frames, built on cantools and can_protocol/stewart.dbc (PDOs, SYNC,
EMCY, heartbeats, NMT); SDO expedited transfers, which a DBC cannot describe, are coded here by
hand after can_protocol/spec.md. Raw integer fields, the same names as the C++ codec's.

    decode(frame_id, data, fd=False) -> (kind, fields)     raises CodecError
    encode(kind, **fields) -> (frame_id, data)              raises CodecError
"""

from __future__ import annotations

import struct
from functools import lru_cache
from typing import Any

from stewart_hil.errors import HilError
from stewart_hil.paths import CAN_PROTOCOL_DIR

DBC_PATH = CAN_PROTOCOL_DIR / "stewart.dbc"
SYNC_COUNTER_MAX = 240
NMT_COMMANDS = {0x01, 0x02, 0x80, 0x81, 0x82}
NMT_STATES = {0x00, 0x04, 0x05, 0x7F}

# kind: (COB-ID base, length, DBC message name prefix, {python field: DBC signal})
_PDO_LIKE: dict[str, tuple[int, int, str, dict[str, str]]] = {
    "tpdo1": (0x180, 6, "TPDO1", {"statusword": "statusword", "position": "position_actual"}),
    "rpdo1": (0x200, 4, "RPDO1", {"controlword": "controlword", "target_force": "target_force"}),
    "tpdo2": (0x280, 6, "TPDO2", {"velocity": "velocity_actual", "force": "force_actual"}),
    "emcy": (
        0x080,
        8,
        "EMCY",
        {"error_code": "error_code", "error_register": "error_register", "vendor": "vendor"},
    ),
    "heartbeat": (0x700, 1, "HEARTBEAT", {"state": "nmt_state"}),
}
_SDO_KINDS = ("download", "upload", "upload_reply", "download_ack", "abort")


class CodecError(HilError, ValueError):
    """A frame that is not the rig's, or a field out of range; `error` is the vectors' name."""

    def __init__(self, error: str, detail: str = "") -> None:
        self.error = error
        super().__init__(f"{error}{': ' + detail if detail else ''}")


@lru_cache(maxsize=1)
def database() -> Any:
    """The DBC, loaded once."""
    import cantools

    return cantools.database.load_file(str(DBC_PATH))


def _dbc_message(prefix: str, node: int) -> Any | None:
    """The DBC message of `node`, or None: the DBC lists the rig's nodes 1..6 (and 127)."""
    try:
        return database().get_message_by_name(f"{prefix}_{node}")
    except KeyError:
        return None


def _le(fmt: str, data: bytes) -> tuple[int, ...]:
    return struct.unpack("<" + fmt, data)


def _check_frame(
    data: bytes, length: int, fd: bool, rtr: bool, ext: bool, err: bool, fd_ok: bool = False
) -> None:
    if err:
        raise CodecError("error_frame")
    if ext:
        raise CodecError("extended_id")
    if fd and not fd_ok:
        raise CodecError("fd_frame")
    if rtr:
        raise CodecError("remote_frame")
    if len(data) != length:
        raise CodecError("wrong_length", f"{len(data)} bytes, expected {length}")


def _decode_pdo_like(kind: str, node: int, data: bytes) -> dict[str, int]:
    """Fields of a PDO, EMCY or heartbeat of `node`: via the DBC for the rig's nodes (1..6 and
    the master), by the same layout for other node ids (the DBC lists only the rig's nodes)."""
    _, _, prefix, names = _PDO_LIKE[kind]
    msg = _dbc_message(prefix, node)
    if msg is None:
        return {"node": node, **_decode_by_layout(kind, data)}
    raw = msg.decode(data, scaling=False, decode_choices=False)
    return {"node": node, **{py: int(raw[sig]) for py, sig in names.items()}}


def _decode_by_layout(kind: str, data: bytes) -> dict[str, int]:
    if kind == "tpdo1":
        sw, pos = _le("Hi", data)
        return {"statusword": sw, "position": pos}
    if kind == "rpdo1":
        cw, force = _le("Hh", data)
        return {"controlword": cw, "target_force": force}
    if kind == "tpdo2":
        vel, force = _le("ih", data)
        return {"velocity": vel, "force": force}
    if kind == "emcy":
        code, reg = _le("HB", data[:3])
        return {
            "error_code": code,
            "error_register": reg,
            "vendor": int.from_bytes(data[3:8], "little"),
        }
    return {"state": data[0]}


def decode(
    frame_id: int,
    data: bytes,
    fd: bool = False,
    rtr: bool = False,
    ext: bool = False,
    err: bool = False,
) -> tuple[str, dict[str, Any]]:
    """Decodes one frame into (kind, fields); raises CodecError with the vectors' error name."""
    data = bytes(data)
    if err:
        raise CodecError("error_frame")
    if ext:
        raise CodecError("extended_id")
    if frame_id == 0x000:
        _check_frame(data, 2, fd, rtr, ext, err)
        if data[0] not in NMT_COMMANDS:
            raise CodecError("bad_command", f"NMT command 0x{data[0]:02x}")
        if data[1] > 127:
            raise CodecError("bad_node", f"node {data[1]}")
        raw = (
            database().get_message_by_name("NMT").decode(data, scaling=False, decode_choices=False)
        )
        return "nmt", {"command": int(raw["command"]), "node": int(raw["node"])}
    if frame_id == 0x080:
        _check_frame(data, 1, fd, rtr, ext, err)
        counter = int(database().get_message_by_name("SYNC").decode(data, scaling=False)["counter"])
        if not 1 <= counter <= SYNC_COUNTER_MAX:
            raise CodecError("out_of_range", f"SYNC counter {counter}")
        return "sync", {"counter": counter}
    for kind, (base, length, _, _) in _PDO_LIKE.items():
        if base < frame_id <= base + 127:
            _check_frame(data, length, fd, rtr, ext, err, fd_ok=kind == "tpdo2")
            fields = _decode_pdo_like(kind, frame_id - base, data)
            if kind == "heartbeat" and fields["state"] not in NMT_STATES:
                raise CodecError("out_of_range", f"NMT state 0x{fields['state']:02x}")
            return kind, fields
    if 0x580 < frame_id <= 0x5FF or 0x600 < frame_id <= 0x67F:
        _check_frame(data, 8, fd, rtr, ext, err)
        return "sdo", _decode_sdo(frame_id, data)
    raise CodecError("unknown_cob_id", f"0x{frame_id:03x}")


def _decode_sdo(frame_id: int, data: bytes) -> dict[str, Any]:
    to_server = frame_id > 0x600
    node = frame_id - (0x600 if to_server else 0x580)
    cs = data[0]
    index, sub, payload = _le("HBI", data[1:8])
    out = {
        "node": node,
        "to_server": to_server,
        "index": index,
        "subindex": sub,
        "value": 0,
        "size": 0,
    }
    if cs == 0x80:
        return {**out, "sdo": "abort", "value": payload}
    ccs = cs >> 5
    expedited, sized = bool(cs & 0x02), bool(cs & 0x01)
    if to_server:
        if ccs == 1:
            kind = "download"
        elif ccs == 2:
            if cs & 0x1F:
                raise CodecError("bad_command", f"SDO command 0x{cs:02x}")
            if payload:
                raise CodecError("out_of_range", "non-zero reserved SDO bytes")
            return {**out, "sdo": "upload"}
        elif ccs in (0, 3, 5, 6):
            raise CodecError("unsupported", "segmented or block SDO transfer")
        else:
            raise CodecError("bad_command", f"SDO command 0x{cs:02x}")
    else:
        if ccs == 2:
            kind = "upload_reply"
        elif ccs == 3:
            if cs != 0x60:
                raise CodecError("bad_command", f"SDO command 0x{cs:02x}")
            if payload:
                raise CodecError("out_of_range", "non-zero reserved SDO bytes")
            return {**out, "sdo": "download_ack"}
        elif ccs in (0, 1, 5, 6):
            raise CodecError("unsupported", "segmented or block SDO transfer")
        else:
            raise CodecError("bad_command", f"SDO command 0x{cs:02x}")
    if not expedited:
        raise CodecError("unsupported", "segmented SDO transfer")
    if not sized or cs & 0x10:
        raise CodecError("bad_command", f"SDO command 0x{cs:02x}")
    size = 4 - ((cs >> 2) & 0x03)
    value = payload & ((1 << (8 * size)) - 1)
    if value != payload:
        raise CodecError("out_of_range", "non-zero unused SDO data bytes")
    return {**out, "sdo": kind, "value": value, "size": size}


def _node(fields: dict[str, Any], lo: int = 1) -> int:
    node = int(fields.get("node", 1))
    if not lo <= node <= 127:
        raise CodecError("bad_node", f"node {node}")
    return node


def encode(kind: str, **fields: Any) -> tuple[int, bytes]:
    """Encodes one message into (frame_id, data); raises CodecError on a field out of range."""
    try:
        if kind == "nmt":
            node = _node(fields, lo=0)
            if fields["command"] not in NMT_COMMANDS:
                raise CodecError("bad_command", f"NMT command {fields['command']}")
            return 0x000, database().get_message_by_name("NMT").encode(
                {"command": fields["command"], "node": node}, scaling=False
            )
        if kind == "sync":
            if not 1 <= fields["counter"] <= SYNC_COUNTER_MAX:
                raise CodecError("out_of_range", f"SYNC counter {fields['counter']}")
            return 0x080, bytes([fields["counter"]])
        if kind in _PDO_LIKE:
            return _encode_pdo_like(kind, fields)
        if kind == "sdo":
            return _encode_sdo(fields)
    except struct.error as e:
        raise CodecError("out_of_range", str(e)) from e
    raise CodecError("unknown_cob_id", f"unknown message kind '{kind}'")


def _encode_pdo_like(kind: str, fields: dict[str, Any]) -> tuple[int, bytes]:
    base, _, prefix, names = _PDO_LIKE[kind]
    node = _node(fields)
    if kind == "heartbeat" and fields["state"] not in NMT_STATES:
        raise CodecError("out_of_range", f"NMT state {fields['state']}")
    msg = _dbc_message(prefix, node)
    if msg is not None:
        try:
            data = msg.encode(
                {sig: fields[py] for py, sig in names.items()}, scaling=False, strict=True
            )
        except Exception as e:  # cantools raises its own error types for ranges
            raise CodecError("out_of_range", str(e)) from e
        return base + node, bytes(data)
    layouts = {"tpdo1": "Hi", "rpdo1": "Hh", "tpdo2": "ih"}
    if kind in layouts:
        return base + node, struct.pack("<" + layouts[kind], *(fields[p] for p in names))
    if kind == "emcy":
        return base + node, struct.pack(
            "<HB", fields["error_code"], fields["error_register"]
        ) + int(fields["vendor"]).to_bytes(5, "little")
    return base + node, bytes([fields["state"]])


def _encode_sdo(f: dict[str, Any]) -> tuple[int, bytes]:
    node = _node(f)
    kind, to_server = f["sdo"], bool(f["to_server"])
    if kind not in _SDO_KINDS:
        raise CodecError("bad_command", f"SDO kind '{kind}'")
    if (to_server and kind in ("upload_reply", "download_ack")) or (
        not to_server and kind in ("download", "upload")
    ):
        raise CodecError("bad_command", f"{kind} in the wrong direction")
    size, value = int(f.get("size", 0)), int(f.get("value", 0))
    sized = kind in ("download", "upload_reply")
    if sized and not 1 <= size <= 4:
        raise CodecError("out_of_range", f"SDO size {size}")
    if sized and not 0 <= value < (1 << (8 * size)):
        raise CodecError("out_of_range", f"SDO value {value} in {size} bytes")
    unused = (4 - size) << 2
    cs = {
        "download": 0x23 | unused,
        "upload": 0x40,
        "upload_reply": 0x43 | unused,
        "download_ack": 0x60,
        "abort": 0x80,
    }[kind]
    payload = value if kind in ("download", "upload_reply", "abort") else 0
    data = struct.pack("<BHBI", cs, f["index"], f["subindex"], payload)
    return (0x600 if to_server else 0x580) + node, data
