"""The rig in Foxglove (stewart_hil.viz, docs/foxglove.md): the scene's geometry is the model's;
`stewart-hil export --mcap` writes every LCM message in Foxglove's schemas, read back with the
mcap reader and the protobuf schemas message for message against the log; a Foxglove WebSocket
client of this repository's own (stewart_hil/viz/client.py, not the SDK's) receives the same topics
live."""

from __future__ import annotations

import json
import math
import threading
import time

import foxglove
import lcm
import numpy as np
import pytest
from stewart_hil import model
from stewart_hil.logs import can_codec
from stewart_hil.paths import import_lcm_types
from stewart_hil.viz import scene
from stewart_hil.viz.client import FoxgloveClient, protobuf_class
from stewart_hil.viz.view import TOPICS, View

RNG = np.random.default_rng(7)
HOME = np.array([0.0, 0.0, 0.395, 0.0, 0.0, 0.0])


def poses(n: int) -> list[np.ndarray]:
    """Random poses about home: +-20 mm, +-0.1 rad (the circle moves 10 mm)."""
    return [HOME + np.r_[RNG.uniform(-0.02, 0.02, 3), RNG.uniform(-0.1, 0.1, 3)] for _ in range(n)]


def rotation_of(q: tuple[float, float, float, float]) -> np.ndarray:
    x, y, z, w = q
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    )


def decode_with_schema(msg: object) -> object:
    """A Foxglove SDK message through its wire form: encoded, decoded by the protobuf schema
    the SDK advertises for it (as a viewer does)."""
    schema = type(msg).get_schema()
    cls = protobuf_class(
        {
            "topic": schema.name,
            "encoding": "protobuf",
            "schemaEncoding": schema.encoding,
            "schemaName": schema.name,
            "schema": __import__("base64").b64encode(schema.data).decode(),
        }
    )
    return cls.FromString(msg.encode())


def test_scene_end_points_are_stewart_model_iks_anchor_points():
    """At random poses the scene's legs run from stewart-model ik's base anchors to its platform
    anchors (1e-12 m), their lengths are ik's L, and the platform transform's quaternion is
    the model's R = Rx Ry Rz."""
    g = scene.geometry()
    ctx = foxglove.Context()
    view = View(g, ctx)
    for pose in poses(5):
        ik = model.query(["--model", "true", "ik", "--pose", *map(repr, map(float, pose))])
        b, a = scene.leg_points(g, pose)
        assert np.max(np.abs(b - ik["base_anchor_m"])) < 1e-12
        assert np.max(np.abs(a - ik["platform_anchor_m"])) < 1e-12
        assert np.max(np.abs(np.linalg.norm(a - b, axis=1) - ik["L"])) < 1e-12
        assert np.max(np.abs(rotation_of(scene.quaternion(pose)) - scene.rotation(pose))) < 1e-14
        up = decode_with_schema(view.scene_update(list(pose), [0.0] * 6, 1))
        legs = next(e for e in up.entities if e.id == "legs")
        assert legs.frame_id == "base" and len(legs.lines) == 6
        for i, line in enumerate(legs.lines):
            got = np.array([[p.x, p.y, p.z] for p in line.points])
            assert (
                np.max(np.abs(got - [ik["base_anchor_m"][i], ik["platform_anchor_m"][i]])) < 1e-12
            )
        # Two end stops per leg on its axis, at the mechanical stops' lengths from B_i.
        lo, hi = g.end_stops_m
        for i in range(6):
            u = (a[i] - b[i]) / np.linalg.norm(a[i] - b[i])
            for j, stop in enumerate((lo[i], hi[i])):
                s = legs.spheres[2 * i + j].pose.position
                assert np.max(np.abs([s.x, s.y, s.z] - (b[i] + u * stop))) < 1e-12


def test_force_colours_read_at_a_glance():
    assert scene.force_colour(0.0, 1500.0) == (0.6, 0.6, 0.6, 1.0)
    assert scene.force_colour(1500.0, 1500.0)[:3] == (1.0, 0.0, 0.0)  # full push: red
    assert scene.force_colour(-3000.0, 1500.0)[:3] == (0.0, 0.3, 1.0)  # beyond full pull: blue


# -- a synthetic log of every channel --------------------------------------------------------

N = 60  # cycles
T0_US = 1_766_000_000_000_000  # the log's first event [us, CLOCK_REALTIME]


def write_rig_log(path) -> dict[str, list]:
    """N cycles of controller status, plant truth and CAN frames (SYNC, six TPDO1, six RPDO1),
    a reaction at cycle 40 and two fault injections; returns the LCM messages written."""
    t = import_lcm_types()
    log = lcm.EventLog(str(path), "w", overwrite=True)
    sent: dict[str, list] = {"status": [], "truth": [], "frames": [], "faults": []}
    seq = 0
    for k in range(1, N + 1):
        us = T0_US + 2000 * k
        pose = HOME + np.r_[0.01 * math.cos(k / 10), 0.01 * math.sin(k / 10), 0, 0, 0, 0.001 * k]
        L = model.query(["--model", "true", "ik", "--pose", *map(repr, map(float, pose))])["L"]
        frames = []
        for cob, data in (
            [(0x080, bytes([k % 240 + 1]))]
            + [
                (
                    0x180 + n,
                    (0x1237).to_bytes(2, "little") + int(L[n - 1] / 1e-7).to_bytes(4, "little"),
                )
                for n in range(1, 7)
            ]
            + [
                (
                    0x200 + n,
                    (0x0F).to_bytes(2, "little") + (100 * n).to_bytes(2, "little", signed=True),
                )
                for n in range(1, 7)
            ]
        ):
            fr = t.can_frame_t()
            fr.seq, fr.id, fr.len, fr.data = seq, cob, len(data), data
            fr.kernel_timestamp_ns = us * 1000 + 10_000 * len(frames)
            seq += 1
            frames.append(fr)
        batch = t.can_batch_t()
        batch.seq, batch.frames, batch.n = k, frames, len(frames)
        log.write_event(us, "CAN_RAW", batch.encode())
        sent["frames"] += frames
        tr = t.plant_truth_t()
        tr.utime, tr.seq, tr.t_s = us, k, 0.002 * k
        tr.pose_m_rad = list(pose)
        tr.leg_length_m = list(L)
        tr.force_applied_n = [100.0 * j - 200 for j in range(6)]
        log.write_event(us + 300, "PLANT_TRUTH", tr.encode())
        sent["truth"].append((us + 300, tr))
        st = t.controller_status_t()
        st.utime, st.seq, st.cycle = us, k, k
        st.run_state = 1 if k < 5 else (2 if k < 40 else 3)
        st.supervisor_state = 2 if k >= 40 else 0
        st.cause = 1 << 1 if k >= 40 else 0
        st.faults = 1 << 1 if k == 40 else 0
        st.leg_length_m = list(L)
        st.leg_length_ref_m = [x + 1e-6 * k for x in L]
        if k >= 5:
            st.pose_m_rad = list(pose + 1e-6)
            st.pose_ref_m_rad = list(pose + 2e-6)
        log.write_event(us + 500, "CONTROLLER_STATUS", st.encode())
        sent["status"].append((us + 500, st))
        if k in (20, 21):
            f = t.fault_injection_t()
            f.utime, f.seq, f.rule, f.name, f.action = us, k, 0, "drop n3", "drop"
            f.to_plant, f.cob_id, f.sync = 0, 0x183, k
            log.write_event(us + 600, "FAULT_INJECTION", f.encode())
            sent["faults"].append((us + 600, f))
    log.write_event(us + 700, "SOMETHING_ELSE", b"x")
    log.close()
    return sent


class JsonDecoderFactory:
    """mcap's decoder factory for the JSON channels."""

    def decoder_for(self, message_encoding: str, schema: object):
        if message_encoding == "json":
            return lambda data: json.loads(data)
        return None


def read_mcap(path) -> dict[str, list[tuple[int, object]]]:
    from mcap.reader import make_reader
    from mcap_protobuf.decoder import DecoderFactory

    got: dict[str, list] = {}
    with path.open("rb") as fh:
        reader = make_reader(fh, decoder_factories=[DecoderFactory(), JsonDecoderFactory()])
        summary = reader.get_summary()
        schemas = {c.topic: summary.schemas[c.schema_id] for c in summary.channels.values()}
        for _, channel, message, decoded in reader.iter_decoded_messages(log_time_order=False):
            got.setdefault(channel.topic, []).append((message.log_time, decoded))
    return got, schemas


def test_export_writes_every_message_in_foxglove_schemas_and_reads_back(tmp_path, capsys):
    """`stewart-hil export LOG --mcap`: read back with the mcap reader and the protobuf schemas,
    message for message: /tf holds each plant truth's platform pose, each status's FK and
    reference pose; /scene each truth's legs; /log the reaction, the run-state changes and
    each injection; the JSON topics each LCM message field for field; /can/frames each frame
    at its kernel time with the DBC's decoding; /bus/stats counts them all."""
    from stewart_hil import cli

    log = tmp_path / "rig.lcmlog"
    sent = write_rig_log(log)
    out = tmp_path / "rig.mcap"
    assert cli.main(["export", str(log), "--mcap", str(out)]) == 0
    printed = capsys.readouterr().out
    assert "skipped 1 events of SOMETHING_ELSE" in printed
    got, schemas = read_mcap(out)
    assert {t: schemas[t].name for t in got} == {t: s for t, (s, _) in TOPICS.items()}
    for t in ("/tf", "/scene", "/log"):
        assert schemas[t].encoding == "protobuf"
    g = scene.geometry()

    # Plant truth: a transform world -> base -> platform and a scene at the same log time.
    tf_by_time: dict[int, list] = {}
    for t_ns, m in got["/tf"]:
        tf_by_time.setdefault(t_ns, []).extend(m.transforms)
    scenes = dict(got["/scene"])
    assert len(got["/plant/truth"]) == len(sent["truth"]) == N
    for (t_us, tr), (t_ns, body) in zip(sent["truth"], got["/plant/truth"], strict=True):
        assert t_ns == t_us * 1000
        assert body["pose_m_rad"] == list(tr.pose_m_rad) and body["seq"] == tr.seq
        tfs = {x.child_frame_id: x for x in tf_by_time[t_ns]}
        assert tfs["base"].parent_frame_id == "world" and tfs["platform"].parent_frame_id == "base"
        p = tfs["platform"]
        assert [p.translation.x, p.translation.y, p.translation.z] == list(tr.pose_m_rad[:3])
        q = (p.rotation.x, p.rotation.y, p.rotation.z, p.rotation.w)
        assert np.max(np.abs(rotation_of(q) - scene.rotation(tr.pose_m_rad))) < 1e-14
        assert p.timestamp.seconds * 10**9 + p.timestamp.nanos == t_ns
        legs = next(e for e in scenes[t_ns].entities if e.id == "legs")
        b, a = scene.leg_points(g, np.array(tr.pose_m_rad))
        ends = np.array([[[q.x, q.y, q.z] for q in ln.points] for ln in legs.lines])
        assert np.max(np.abs(ends - np.stack([b, a], axis=1))) < 1e-15
        colours = [(ln.color.r, ln.color.g, ln.color.b) for ln in legs.lines]
        want = [scene.force_colour(f, g.max_force_n)[:3] for f in tr.force_applied_n]
        assert np.max(np.abs(np.array(colours) - want)) < 1e-6  # float32 colours

    # Controller status: every field, the tracking error, FK and reference frames once the law
    # runs (before, the record's poses are zeros and no frame is drawn).
    assert len(got["/controller/status"]) == N
    ref_last = None
    for (t_us, st), (t_ns, body) in zip(sent["status"], got["/controller/status"], strict=True):
        assert t_ns == t_us * 1000
        for name in st.__slots__:
            assert body[name] == (
                list(v) if isinstance(v := getattr(st, name), (list, tuple)) else v
            ), name
        want = (
            [r - x for r, x in zip(ref_last, st.leg_length_m, strict=True)]
            if ref_last
            else [0.0] * 6
        )
        assert body["tracking_error_m"] == want
        ref_last = list(st.leg_length_ref_m)
        tfs = {x.child_frame_id: x for x in tf_by_time.get(t_ns, [])}
        if st.cycle < 5:
            assert not tfs
            continue
        for child, pose in (("platform_fk", st.pose_m_rad), ("reference", st.pose_ref_m_rad)):
            x = tfs[child]
            assert x.parent_frame_id == "base"
            assert [x.translation.x, x.translation.y, x.translation.z] == list(pose[:3])

    # Logs: the run-state changes, the reaction (once, at cycle 40), each injection.
    logs = [m.message for _, m in got["/log"]]
    assert logs[0] == "cycle 1: enabling" and "cycle 5: enabling -> running" in logs
    reactions = [s for s in logs if "reaction" in s]
    assert reactions == [
        "cycle 40: reaction: implausible position -> quick stop (faults: implausible position)"
    ]
    assert sum("rule 0 'drop n3': drop 0x183 (plant -> controller)" in s for s in logs) == 2
    assert [b for _, b in got["/faults/injection"]] == [
        {k: getattr(f, k) for k in f.__slots__} for _, f in sent["faults"]
    ]

    # Frames: each at its kernel time; the DBC's names and physical values.
    assert len(got["/can/frames"]) == len(sent["frames"]) == 13 * N
    for fr, (t_ns, body) in zip(sent["frames"], got["/can/frames"], strict=True):
        assert t_ns == fr.kernel_timestamp_ns and body["id"] == fr.id
        assert body["data"] == list(fr.data) and body["seq"] == fr.seq
        msg = can_codec.database().get_message_by_frame_id(fr.id)
        assert body["message"] == msg.name
        assert body["signals"] == pytest.approx(
            dict(msg.decode(bytes(fr.data), decode_choices=False))
        )
    tpdo = next(b for _, b in got["/can/frames"] if b["message"] == "TPDO1_3")
    assert tpdo["node"] == 3 and set(tpdo["signals"]) == {"statusword", "position_actual"}
    stats = [b for _, b in got["/bus/stats"]]
    assert sum(s["frames"] for s in stats) == 13 * N and stats[0]["by_message"]["SYNC"] > 0
    assert all(s["frames_lost"] == 0 for s in stats)


def test_export_refuses_what_it_cannot_read(tmp_path):
    from stewart_hil.logs.mcap_export import McapExportError, export_mcap

    with pytest.raises(McapExportError, match="no such log file"):
        export_mcap(tmp_path / "none.lcmlog", tmp_path / "x.mcap")
    bad = tmp_path / "bad.lcmlog"
    bad.write_bytes(b"not a log")
    with pytest.raises(McapExportError, match="none of the channels"):
        export_mcap(bad, tmp_path / "x.mcap")
    assert not (tmp_path / "x.mcap").exists()


def test_a_websocket_client_receives_the_topics_live(tmp_path):
    """The SDK's server on 127.0.0.1 with the View fed LCM events as `stewart-hil live` feeds
    it: this repository's own client gets serverInfo, every topic advertised with its schema,
    and, subscribed to /tf and /plant/truth, the platform pose of each truth sent after; the
    topics nobody subscribed to are not built."""
    log = tmp_path / "rig.lcmlog"
    sent = write_rig_log(log)
    ctx = foxglove.Context()
    view = View(scene.geometry(), ctx)
    server = foxglove.start_server(name="stewart-hil", host="127.0.0.1", port=0, context=ctx)
    try:
        with FoxgloveClient("127.0.0.1", server.port, read_timeout_s=20) as c:
            t = import_lcm_types()
            first = sent["truth"][0][1]
            view.event("PLANT_TRUTH", first.encode(), time.time_ns())  # channels advertise
            st = sent["status"][0][1]
            view.event("CONTROLLER_STATUS", st.encode(), time.time_ns())
            batch = t.can_batch_t()
            batch.frames, batch.n = sent["frames"][:13], 13
            view.event("CAN_RAW", batch.encode(), time.time_ns())
            view.event("FAULT_INJECTION", sent["faults"][0][1].encode(), time.time_ns())
            view.flush()
            chans = c.wait_for_topics(set(TOPICS), timeout_s=10)
            assert c.server_info["name"] == "stewart-hil"
            for topic, (schema, _) in TOPICS.items():
                assert chans[topic]["schemaName"] == schema
            tf_cls = protobuf_class(chans["/tf"])
            c.subscribe({1: chans["/tf"]["id"], 2: chans["/plant/truth"]["id"]})
            time.sleep(0.5)  # the server takes the subscription in
            want = [tr for _, tr in sent["truth"][1:]]

            def feed() -> None:
                for tr in want:
                    view.event("PLANT_TRUTH", tr.encode(), time.time_ns())

            threading.Thread(target=feed).start()
            poses, truths = [], []
            end = time.monotonic() + 20
            while len(poses) < len(want) and time.monotonic() < end:
                m = c.handle(*c.receive())
                if m is None:
                    continue
                if m.subscription == 1:
                    tfs = {x.child_frame_id: x for x in tf_cls.FromString(m.payload).transforms}
                    p = tfs["platform"].translation
                    poses.append([p.x, p.y, p.z])
                else:
                    truths.append(json.loads(m.payload))
            assert poses == [list(tr.pose_m_rad[:3]) for tr in want]
            # What no client subscribed to was never built: the scene, the frames, the log.
            built = view.counts.messages
            assert built["/tf"] == built["/plant/truth"] == len(want), built
            assert not {"/scene", "/can/frames", "/log", "/controller/status"} & set(built)
    finally:
        server.stop()


def test_the_shipped_layout_is_the_generators_and_names_only_served_fields():
    """tools/stewart_hil/viz/stewart-hil.layout.json is `python -m stewart_hil.viz.layout`'s
    output, and every message path in it is a topic the view serves, with a field its schema
    has: the one layout opens a live run and a recorded one."""
    from stewart_hil.viz import layout

    assert layout.LAYOUT_FILE.read_text() == layout.text()
    text = layout.LAYOUT_FILE.read_text()
    paths = layout.message_paths(text)
    assert "/controller/status.tracking_error_m" in paths and "/log" in paths, paths
    ctx = foxglove.Context()
    view = View(scene.geometry(), ctx)
    schemas = {
        "/controller/status": view.status_ch.schema(),
        "/plant/truth": view.truth_ch.schema(),
        "/bus/stats": view.bus_ch.schema(),
    }
    for path in paths:
        topic, _, fld = path.partition(".")
        assert topic in TOPICS, path
        if fld:
            props = json.loads(schemas[topic].data)["properties"]
            assert fld in props, path
    assert '"followTf": "base"' in text
