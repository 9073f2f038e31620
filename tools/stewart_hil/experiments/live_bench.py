"""`stewart-hil bench-live`: the realtime rig's figures with and without the live Foxglove view,
the arms in turn in one session, so all see the same machine.

Each run is `stewart-hil run --clock realtime` (in the test guest where this machine has no
vcan0); a run with a viewer adds `--live --live-wait` and a client here (stewart_hil.viz.client)
that subscribes to the shipped layout's topics, or to every topic, and reads all it is sent, as
a Foxglove window would, through the guest's forwarded port. The table: the controller's wake-up
latency, late cycles, overruns and compute time, the plant's lag behind the SYNCs, the tracking
error, and what the viewer received.
"""

from __future__ import annotations

import json
import socket
import statistics
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path

from stewart_hil.rig.run import RunOptions, run_rig

# (label, source file in the run folder, key, scale to the unit in the label)
FIGURES = (
    ("wake-up p50 [us]", "logs/controller.json", "wakeup_latency_p50_us", 1.0),
    ("wake-up p99 [us]", "logs/controller.json", "wakeup_latency_p99_us", 1.0),
    ("wake-up max [us]", "logs/controller.json", "wakeup_latency_max_us", 1.0),
    ("late cycles", "logs/controller.json", "late_cycles", 1.0),
    ("overruns", "logs/controller.json", "overruns", 1.0),
    ("compute max [us]", "logs/controller.json", "compute_max_us", 1.0),
    ("plant lag max [ms]", "logs/plant.json", "max_lag_s", 1e3),
    ("plant slips", "logs/plant.json", "realtime_slips", 1.0),
    ("rms error [um]", "summary.json", "rms_error_um", 1.0),
)


@dataclass(eq=False)  # a thread is hashed by identity
class Viewer(threading.Thread):
    """A client on 127.0.0.1:`port` subscribed to `topics` until the server goes."""

    port: int
    limit_s: float
    topics: frozenset[str]
    received: dict[str, int] = field(default_factory=dict)
    error: str = ""

    def __post_init__(self) -> None:
        super().__init__(daemon=True)

    def run(self) -> None:
        from stewart_hil.viz.client import FoxgloveClient
        from stewart_hil.viz.view import TOPICS

        end = time.monotonic() + self.limit_s
        try:
            while True:
                try:
                    c = FoxgloveClient("127.0.0.1", self.port)
                    c.wait_for_topics(set(TOPICS), timeout_s=60)
                    break
                except (OSError, ConnectionError, TimeoutError):
                    if time.monotonic() > end:
                        raise
                    time.sleep(0.5)
            with c:
                ids = sorted(cid for cid, ch in c.channels.items() if ch["topic"] in self.topics)
                topic_of = {sub: c.channels[cid]["topic"] for sub, cid in enumerate(ids, start=1)}
                c.subscribe(dict(enumerate(ids, start=1)))
                while time.monotonic() < end:
                    try:
                        m = c.handle(*c.receive())
                    except (ConnectionError, OSError):
                        return
                    if m is not None:
                        t = topic_of.get(m.subscription, "?")
                        self.received[t] = self.received.get(t, 0) + 1
        except Exception as e:  # noqa: BLE001 - reported in the table
            self.error = f"{type(e).__name__}: {e}"


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _figures(run: Path) -> dict[str, float]:
    out: dict[str, float] = {}
    for label, rel, key, scale in FIGURES:
        d = json.loads((run / rel).read_text())
        out[label] = float(d[key]) * scale
    return out


# The arms: no viewer; a Foxglove window with the shipped layout (the topics it subscribes to);
# a viewer of every topic (the frames, decoded, are most of the server's work).
ARMS = ("without", "layout", "every")


def run_bench(duration_s: float, repeat: int, out: Path) -> dict:
    """`repeat` rounds of one run per arm, on the guest's realtime rig file (GUEST_RT: 50 Hz,
    what the TCG guest's CPU holds); the figures of each and the medians per arm."""
    from stewart_hil.paths import write_rig_variant
    from stewart_hil.rig.guest import GUEST_RT
    from stewart_hil.viz import layout
    from stewart_hil.viz.view import TOPICS

    subscribed = {"layout": frozenset(layout.topics()), "every": frozenset(TOPICS)}
    rig = write_rig_variant(out / "rig", GUEST_RT)
    rows = []
    for i in range(repeat):
        for arm in ARMS:
            folder = out / f"{arm}-{i + 1}"
            o = RunOptions(
                clock="realtime", config=rig, duration_s=duration_s, out=folder, plots=False
            )
            viewer = None
            if arm in subscribed:
                o.live_port, o.live_wait = _free_port(), True
                viewer = Viewer(o.live_port, 600.0 + 10 * duration_s, subscribed[arm])
                viewer.start()
            rc = run_rig(o)
            row = {"arm": arm, "run": i + 1, "rc": rc, **_figures(folder)}
            if viewer:
                viewer.join(timeout=60)
                live = json.loads((folder / "logs" / "live.json").read_text())
                row["lcm events served"] = live["lcm_events"]
                row["messages received"] = sum(viewer.received.values())
                row["viewer error"] = viewer.error
            rows.append(row)
    medians = {
        arm: {
            label: statistics.median(r[label] for r in rows if r["arm"] == arm)
            for label, *_ in FIGURES
        }
        for arm in ARMS
    }
    result = {
        "rate_hz": float(GUEST_RT["rate_hz"]),
        "duration_s": duration_s,
        "rows": rows,
        "medians": medians,
    }
    (out / "bench-live.json").write_text(json.dumps(result, indent=1) + "\n")
    return result


def table(result: dict) -> list[str]:
    """The medians per arm, one line per figure, as Markdown."""
    n = sum(r["arm"] == ARMS[0] for r in result["rows"])
    lines = [
        f"{result['rate_hz']:g} Hz realtime, {result['duration_s']:g} s each, medians of {n} "
        "runs per arm, the arms in turn",
        "",
        "| figure | no viewer | a viewer on the layout's topics | a viewer on every topic |",
        "|---|---|---|---|",
    ]
    for label, *_ in FIGURES:
        cells = " | ".join(f"{result['medians'][arm][label]:g}" for arm in ARMS)
        lines.append(f"| {label} | {cells} |")
    got = {
        arm: ", ".join(str(r["messages received"]) for r in result["rows"] if r["arm"] == arm)
        for arm in ARMS[1:]
    }
    lines.append(f"| messages the viewer received per run | | {got['layout']} | {got['every']} |")
    return lines
