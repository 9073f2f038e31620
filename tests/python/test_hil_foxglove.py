"""`stewart-hil run --live` on vcan: while a lockstep rig runs, a Foxglove WebSocket client of
this repository's own (stewart_hil/viz/client.py, written from RFC 6455 and Foxglove's
ws-protocol, not the SDK) connects, receives serverInfo and every topic advertised with its
schema, subscribes, and decodes transforms whose platform pose is the plant's truth of the same
cycles in the run's LCM log: every cycle's, since --live-wait starts the rig once the client has
subscribed."""

from __future__ import annotations

import socket
import threading
import time

import lcm
import numpy as np
import pytest
from stewart_hil.paths import import_lcm_types
from stewart_hil.viz import scene
from stewart_hil.viz.client import FoxgloveClient, protobuf_class
from stewart_hil.viz.view import TOPICS

pytestmark = pytest.mark.hil


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class Watcher(threading.Thread):
    """Connects as soon as the run's server is up; collects /tf and /plant/truth until the
    server goes away with the run."""

    def __init__(self, port: int, limit_s: float) -> None:
        super().__init__(daemon=True)
        self.port, self.limit_s = port, limit_s
        self.error: BaseException | None = None
        self.info: dict | None = None
        self.channels: dict[str, dict] = {}
        self.tf: list[tuple[int, object]] = []  # (log time, FrameTransforms)
        self.truth: list[tuple[int, bytes]] = []  # (log time, JSON)

    def run(self) -> None:
        end = time.monotonic() + self.limit_s
        try:
            while True:
                try:
                    c = FoxgloveClient("127.0.0.1", self.port)
                    break
                except OSError:
                    if time.monotonic() > end:
                        raise
                    time.sleep(0.2)
            with c:
                self.channels = c.wait_for_topics(set(TOPICS), timeout_s=60)
                self.info = c.server_info
                tf_cls = protobuf_class(self.channels["/tf"])
                c.subscribe({1: self.channels["/tf"]["id"], 2: self.channels["/plant/truth"]["id"]})
                while time.monotonic() < end:
                    try:
                        m = c.handle(*c.receive())
                    except (ConnectionError, OSError):
                        return  # the run ended and its server with it
                    if m is None:
                        continue
                    if m.subscription == 1:
                        self.tf.append((m.log_time_ns, tf_cls.FromString(m.payload)))
                    else:
                        self.truth.append((m.log_time_ns, m.payload))
        except BaseException as e:  # noqa: BLE001 - reported by the test
            self.error = e


def test_a_client_sees_the_running_rigs_plant_truth_as_transforms(
    tmp_path, stewart_hil_cli, lcm_url
):
    import json

    port = free_port()
    out = tmp_path / "run"
    w = Watcher(port, limit_s=600)
    w.start()
    r = stewart_hil_cli(
        "run", "--clock", "lockstep", "--duration", "1", "--no-plots", "--out", str(out),
        "--live", "--live-port", str(port), "--live-wait",
    )  # fmt: skip
    assert r.returncode == 0, r.stdout + r.stderr
    w.join(timeout=60)
    assert w.error is None, repr(w.error)
    assert w.info and w.info["name"] == "stewart-hil"
    for topic, (schema, _) in TOPICS.items():
        assert w.channels[topic]["schemaName"] == schema, topic
    assert w.channels["/tf"]["encoding"] == "protobuf"

    # The run's own log: plant truth by sequence number.
    types = import_lcm_types()
    logged = {}
    src = lcm.EventLog(str(out / "rig.lcmlog"), "r")
    for ev in src:
        if ev.channel == "PLANT_TRUTH":
            m = types.plant_truth_t.decode(ev.data)
            logged[m.seq] = list(m.pose_m_rad)
    src.close()
    # Each platform transform and the truth message logged at the same time are one cycle's:
    # the pose is that cycle's in the log, to the bit (translation) and to rounding (rotation).
    truth_at = {t: json.loads(p) for t, p in w.truth}
    matched = 0
    for t, msg in w.tf:
        tfs = {x.child_frame_id: x for x in msg.transforms}
        if "platform" not in tfs:
            continue  # the controller's frames (platform_fk, reference)
        want = logged[truth_at[t]["seq"]]
        p = tfs["platform"]
        assert [p.translation.x, p.translation.y, p.translation.z] == want[:3]
        q = (p.rotation.x, p.rotation.y, p.rotation.z, p.rotation.w)
        assert np.max(np.abs(np.array(q) - scene.quaternion(want))) < 1e-15
        matched += 1
    # --live-wait: the rig started once this client had subscribed, so every truth the plant
    # published is here (the server drops only for a client 1024 messages behind).
    live = (out / "logs" / "live.json").read_text()
    assert matched == len(logged) > 0, (matched, len(logged), len(w.tf), len(w.truth), live)
    assert "waiting up to" in r.stdout
    # And the server took nothing from the rig's own record: the log holds every truth the plant
    # published (lcm-logger keeps pace; a server beside it at nice 0 once made it lose some).
    plant = json.loads((out / "logs" / "plant.json").read_text())
    assert plant["lcm_published"] == len(logged), plant["lcm_published"]
