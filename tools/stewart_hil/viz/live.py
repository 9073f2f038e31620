"""`stewart-hil live`: a Foxglove WebSocket server fed by a running rig's LCM channels.

A process of its own beside the rig, niced, subscribing to CONTROLLER_STATUS, PLANT_TRUTH,
FAULT_INJECTION and CAN_RAW: the rig's processes publish to LCM whether anyone watches or not,
so this one only reads. What it serves is stewart_hil.viz.view's topics (docs/foxglove.md).
"""

from __future__ import annotations

import json
import os
import signal
import sys
import time
from dataclasses import dataclass
from pathlib import Path

from stewart_hil.errors import HilError

DEFAULT_PORT = 8765  # Foxglove's default for a WebSocket connection
# Below the rig's processes, which run at 0 (or SCHED_FIFO): the rig and its logger come first
# (beside a lockstep rig in the TCG guest at 0 it took the CPU lcm-logger needed, and the log
# lost messages); the server queues what it is behind on and catches up.
NICE = 10


# The line each subscription prints (`stewart-hil run --live-wait` waits for it on /tf).
SUBSCRIBED = "stewart-live: client {client} subscribed to {topic}"


class _Subscriptions:
    """The server's listener: each client's subscriptions and their ends, one line each."""

    def on_subscribe(self, client: object, channel: object) -> None:
        topic = getattr(channel, "topic", "?")
        print(SUBSCRIBED.format(client=getattr(client, "id", "?"), topic=topic), flush=True)

    def on_unsubscribe(self, client: object, channel: object) -> None:
        topic = getattr(channel, "topic", "?")
        print(f"stewart-live: client {getattr(client, 'id', '?')} left {topic}", flush=True)


# At a stop: keep showing queued events until none came for DRAIN_QUIET_MS, at most DRAIN_S.
DRAIN_QUIET_MS = 200
DRAIN_S = 60.0
# Messages queued per channel while the server is behind: a minute of the 500 Hz rig's CAN_RAW
# batches (one to two per cycle), about 60 MB at their 1 kB at most.
QUEUE_CAPACITY = 60_000


class LiveError(HilError):
    """The live server cannot start (port taken, bad LCM URL, SDK missing)."""


@dataclass
class LiveOptions:
    lcm_url: str
    port: int = DEFAULT_PORT
    host: str = "127.0.0.1"
    rig_file: Path | None = None
    wall_limit_s: float | None = None  # stop after this long [s]; None: until SIGINT/SIGTERM
    summary: Path | None = None  # write the counts here as JSON at the end


def serve(o: LiveOptions) -> int:
    """Serves until SIGINT/SIGTERM (or `wall_limit_s`); prints where, and the counts at the end."""
    import lcm

    from stewart_hil.paths import require

    foxglove = require("foxglove", "foxglove")
    from stewart_hil.viz import scene
    from stewart_hil.viz.view import LCM_CHANNELS, View

    if not o.lcm_url.endswith("ttl=0"):
        raise LiveError(f"LCM URL {o.lcm_url} must end with ttl=0 (nothing may leave this machine)")
    try:
        os.nice(NICE)
    except OSError:
        pass
    ctx = foxglove.Context()
    view = View(scene.geometry(o.rig_file), ctx)
    try:
        server = foxglove.start_server(
            name="stewart-hil",
            host=o.host,
            port=o.port,
            context=ctx,
            server_listener=_Subscriptions(),
        )
    except Exception as e:  # noqa: BLE001 - the SDK's own error kinds
        raise LiveError(f"cannot serve on {o.host}:{o.port}: {e}") from e
    # The logger's large receive buffer: this process falls behind a burst (the TCG guest's
    # lockstep rig) and must not lose what the kernel would drop from a default-sized one.
    from stewart_hil.rig.processes import LOGGER_RCVBUF

    sep = "&" if "?" in o.lcm_url else "?"
    try:
        lc = lcm.LCM(f"{o.lcm_url}{sep}recv_buf_size={LOGGER_RCVBUF}")
    except (OSError, RuntimeError) as e:
        server.stop()
        raise LiveError(f"LCM {o.lcm_url}: {e}") from e
    events = 0

    def on_event(channel: str, data: bytes) -> None:
        nonlocal events
        events += 1
        view.event(channel, data, time.time_ns())

    for ch in LCM_CHANNELS:
        # LCM keeps 30 messages per subscription for a handler that is behind and drops the
        # rest: this one queues a burst instead and catches up (QUEUE_CAPACITY).
        lc.subscribe(ch, on_event).set_queue_capacity(QUEUE_CAPACITY)
    stop = False

    def on_signal(signum: int, frame: object) -> None:
        nonlocal stop
        stop = True

    signal.signal(signal.SIGINT, on_signal)
    signal.signal(signal.SIGTERM, on_signal)
    print(
        f"stewart-live: serving ws://{o.host}:{server.port} (Foxglove: Open connection -> "
        f"Foxglove WebSocket) from LCM {o.lcm_url}",
        flush=True,
    )
    t0 = time.monotonic()
    try:
        while not stop:
            if o.wall_limit_s is not None and time.monotonic() - t0 > o.wall_limit_s:
                break
            try:
                lc.handle_timeout(100)
            except OSError:
                # lcm's wait returns -1 when a signal interrupts it (EINTR); the call below lets
                # the signal's handler run, and a stop is then no error.
                time.sleep(0.01)
                if not stop:
                    raise
        # What the rig published before the stop and this process has not shown yet is still
        # in its socket's buffer: shown before the end (a burst outruns the server in the TCG
        # guest), within DRAIN_S.
        drained_by = time.monotonic() + DRAIN_S
        try:
            while time.monotonic() < drained_by and lc.handle_timeout(DRAIN_QUIET_MS) > 0:
                pass
        except OSError:
            pass  # a second signal: end now
    finally:
        view.flush()
        server.stop()
    counts = {
        "lcm_events": events,
        "messages": view.counts.messages,
        "skipped": view.counts.skipped,
        "port": o.port,
    }
    if o.summary:
        o.summary.write_text(json.dumps(counts, indent=1) + "\n")
    per = ", ".join(f"{t} {k}" for t, k in sorted(view.counts.messages.items()))
    print(f"stewart-live: {events} LCM events served as {per or 'nothing'}", file=sys.stderr)
    return 0
