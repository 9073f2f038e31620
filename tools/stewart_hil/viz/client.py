"""A Foxglove WebSocket client written from the protocols, not from the SDK: RFC 6455 (the
opening handshake, masked client frames, fragmented and control frames) and Foxglove's
ws-protocol v1 (serverInfo, advertise, subscribe, binary messageData). The tests check with it
what `stewart-hil live` serves as a viewer receives it.
"""

from __future__ import annotations

import base64
import hashlib
import json
import os
import socket
import struct
import time
from dataclasses import dataclass
from typing import Any

from stewart_hil.errors import HilError

# The SDK's servers speak "foxglove.sdk.v1", ws-protocol v1 under a new name (the same messages);
# older servers "foxglove.websocket.v1". The client offers both and takes the server's choice.
SUBPROTOCOLS = ("foxglove.sdk.v1", "foxglove.websocket.v1")
_GUID = "258EAFA5-E914-47DA-95CA-C5AB0DC85B11"  # RFC 6455 section 1.3
OP_TEXT, OP_BINARY, OP_CLOSE, OP_PING, OP_PONG, OP_CONT = 0x1, 0x2, 0x8, 0x9, 0xA, 0x0
MESSAGE_DATA = 0x01  # ws-protocol: server binary opcode


class ProtocolError(HilError):
    """The server broke RFC 6455 or the Foxglove protocol."""


@dataclass
class Message:
    """One messageData: the subscription, the log time [ns] and the payload."""

    subscription: int
    log_time_ns: int
    payload: bytes


class FoxgloveClient:
    """A blocking client on a TCP socket; `connect` does the opening handshake."""

    def __init__(
        self, host: str, port: int, timeout_s: float = 10.0, read_timeout_s: float | None = None
    ) -> None:
        """Connects and does the handshake within `timeout_s`; then each read waits up to
        `read_timeout_s` (None: until data or the server's close)."""
        self.sock = socket.create_connection((host, port), timeout=timeout_s)
        self.buf = b""
        self._handshake(host, port)
        self.sock.settimeout(read_timeout_s)
        self.server_info: dict[str, Any] | None = None
        self.channels: dict[int, dict[str, Any]] = {}

    def close(self) -> None:
        try:
            self._send(OP_CLOSE, struct.pack(">H", 1000))
        except OSError:
            pass
        self.sock.close()

    def __enter__(self) -> FoxgloveClient:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # -- RFC 6455 --------------------------------------------------------------------------------

    def _handshake(self, host: str, port: int) -> None:
        key = base64.b64encode(os.urandom(16)).decode()
        offered = ", ".join(SUBPROTOCOLS)
        req = (
            f"GET / HTTP/1.1\r\nHost: {host}:{port}\r\nUpgrade: websocket\r\n"
            f"Connection: Upgrade\r\nSec-WebSocket-Key: {key}\r\n"
            f"Sec-WebSocket-Version: 13\r\nSec-WebSocket-Protocol: {offered}\r\n\r\n"
        )
        self.sock.sendall(req.encode())
        while b"\r\n\r\n" not in self.buf:
            self._fill()
        head, self.buf = self.buf.split(b"\r\n\r\n", 1)
        lines = head.decode("latin-1").split("\r\n")
        if not lines[0].startswith("HTTP/1.1 101"):
            raise ProtocolError(f"no switch to WebSocket: {lines[0]!r}")
        fields = {k.strip().lower(): v.strip() for k, v in (ln.split(":", 1) for ln in lines[1:])}
        want = base64.b64encode(hashlib.sha1((key + _GUID).encode()).digest()).decode()
        if fields.get("sec-websocket-accept") != want:
            raise ProtocolError(f"bad Sec-WebSocket-Accept {fields.get('sec-websocket-accept')!r}")
        self.subprotocol = fields.get("sec-websocket-protocol")
        if self.subprotocol not in SUBPROTOCOLS:
            raise ProtocolError(f"subprotocol {self.subprotocol!r}, not one of {SUBPROTOCOLS}")

    def _fill(self) -> None:
        chunk = self.sock.recv(65536)
        if not chunk:
            raise ConnectionError("the server closed the connection")
        self.buf += chunk

    def _take(self, n: int) -> bytes:
        while len(self.buf) < n:
            self._fill()
        out, self.buf = self.buf[:n], self.buf[n:]
        return out

    def _frame(self) -> tuple[bool, int, bytes]:
        b0, b1 = self._take(2)
        fin, opcode = bool(b0 & 0x80), b0 & 0x0F
        if b0 & 0x70:
            raise ProtocolError("reserved bits set without an extension")
        if b1 & 0x80:
            raise ProtocolError("a server frame is masked (RFC 6455 5.1)")
        n = b1 & 0x7F
        if n == 126:
            (n,) = struct.unpack(">H", self._take(2))
        elif n == 127:
            (n,) = struct.unpack(">Q", self._take(8))
        return fin, opcode, self._take(n)

    def _send(self, opcode: int, payload: bytes) -> None:
        mask = os.urandom(4)
        n = len(payload)
        head = bytes([0x80 | opcode])
        if n < 126:
            head += bytes([0x80 | n])
        elif n < 1 << 16:
            head += bytes([0x80 | 126]) + struct.pack(">H", n)
        else:
            head += bytes([0x80 | 127]) + struct.pack(">Q", n)
        body = bytes(b ^ mask[i % 4] for i, b in enumerate(payload))
        self.sock.sendall(head + mask + body)

    def receive(self) -> tuple[int, bytes]:
        """The next data message (opcode, payload), answering pings on the way."""
        parts: list[bytes] = []
        first = None
        while True:
            fin, op, data = self._frame()
            if op == OP_PING:
                self._send(OP_PONG, data)
                continue
            if op == OP_PONG:
                continue
            if op == OP_CLOSE:
                raise ConnectionError(f"the server closed: {data[2:]!r}")
            if op != OP_CONT:
                first = op
            elif first is None:
                raise ProtocolError("a continuation frame without a first frame")
            parts.append(data)
            if fin:
                return first, b"".join(parts)

    # -- Foxglove ws-protocol v1 -----------------------------------------------------------------

    def send_json(self, obj: dict[str, Any]) -> None:
        self._send(OP_TEXT, json.dumps(obj).encode())

    def handle(self, op: int, payload: bytes) -> Message | None:
        """Takes serverInfo/advertise/unadvertise in; returns a messageData, else None."""
        if op == OP_TEXT:
            msg = json.loads(payload)
            kind = msg.get("op")
            if kind == "serverInfo":
                self.server_info = msg
            elif kind == "advertise":
                for ch in msg["channels"]:
                    self.channels[int(ch["id"])] = ch
            elif kind == "unadvertise":
                for cid in msg["channelIds"]:
                    self.channels.pop(int(cid), None)
            return None
        if op == OP_BINARY and payload and payload[0] == MESSAGE_DATA:
            sub, t = struct.unpack_from("<IQ", payload, 1)
            return Message(sub, t, payload[13:])
        return None

    def wait_for_topics(self, topics: set[str], timeout_s: float) -> dict[str, dict[str, Any]]:
        """Reads until every topic in `topics` is advertised; topic -> channel."""
        end = time.monotonic() + timeout_s
        while time.monotonic() < end:
            have = {ch["topic"]: ch for ch in self.channels.values()}
            if self.server_info and topics <= set(have):
                return have
            self.handle(*self.receive())
        raise TimeoutError(f"not advertised within {timeout_s} s: {topics - set(have)}")

    def subscribe(self, channel_ids: dict[int, int]) -> None:
        """subscription id -> channel id."""
        subs = [{"id": s, "channelId": c} for s, c in channel_ids.items()]
        self.send_json({"op": "subscribe", "subscriptions": subs})


def protobuf_class(channel: dict[str, Any]) -> type:
    """The message class of a protobuf channel from its advertised schema (a base64
    FileDescriptorSet), as a viewer builds it."""
    from google.protobuf import descriptor_pb2, descriptor_pool, message_factory

    if channel["encoding"] != "protobuf" or channel.get("schemaEncoding", "protobuf") != "protobuf":
        raise ProtocolError(f"{channel['topic']}: not protobuf: {channel['encoding']}")
    fds = descriptor_pb2.FileDescriptorSet.FromString(base64.b64decode(channel["schema"]))
    pool = descriptor_pool.DescriptorPool()
    for f in fds.file:
        pool.Add(f)
    return message_factory.GetMessageClass(pool.FindMessageTypeByName(channel["schemaName"]))
