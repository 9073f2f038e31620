"""The Python codec (cantools + DBC) against the hand-written vectors, its round trips over the
full ranges (hypothesis), and agreement with the C++ codec in both directions; the EDS loads in
the `canopen` package with the objects of spec.md."""

from __future__ import annotations

import json
import subprocess
from pathlib import Path

import pytest
from conftest import project_binary
from hypothesis import given, settings
from hypothesis import strategies as st
from stewart_hil.logs import can_codec
from stewart_hil.paths import ROOT

VECTORS = sorted((ROOT / "can_protocol" / "vectors").glob("*.json"))


def _frame(v: dict) -> tuple[int, bytes, dict]:
    flags = set(v.get("flags", []))
    kw = {"fd": "fd" in flags, "rtr": "rtr" in flags, "ext": "ext" in flags, "err": "err" in flags}
    return int(v["id"], 16), bytes.fromhex(v["data"]), kw


@pytest.mark.parametrize("path", VECTORS, ids=lambda p: p.stem)
def test_vectors(path: Path):
    doc = json.loads(path.read_text())
    assert doc["valid"], path
    for v in doc["valid"]:
        fid, data, kw = _frame(v)
        kind, fields = can_codec.decode(fid, data, **kw)
        assert kind == doc["message"], v["name"]
        assert fields == v["fields"], v["name"]
        assert can_codec.encode(kind, **fields) == (fid, data), v["name"]
    for v in doc["invalid"]:
        fid, data, kw = _frame(v)
        with pytest.raises(can_codec.CodecError) as e:
            can_codec.decode(fid, data, **kw)
        assert e.value.error == v["error"], v["name"]


def test_every_message_kind_has_a_vector_file():
    assert {p.stem for p in VECTORS} == {
        "nmt",
        "sync",
        "emcy",
        "heartbeat",
        "tpdo1",
        "rpdo1",
        "tpdo2",
        "sdo",
    }


nodes = st.integers(1, 127)
u16, i16 = st.integers(0, 0xFFFF), st.integers(-(2**15), 2**15 - 1)
i32 = st.integers(-(2**31), 2**31 - 1)
messages = st.one_of(
    st.builds(
        lambda n, s, p: ("tpdo1", {"node": n, "statusword": s, "position": p}), nodes, u16, i32
    ),
    st.builds(
        lambda n, c, f: ("rpdo1", {"node": n, "controlword": c, "target_force": f}), nodes, u16, i16
    ),
    st.builds(lambda n, v, f: ("tpdo2", {"node": n, "velocity": v, "force": f}), nodes, i32, i16),
    st.builds(lambda c: ("sync", {"counter": c}), st.integers(1, 240)),
    st.builds(
        lambda n, c, r, v: ("emcy", {"node": n, "error_code": c, "error_register": r, "vendor": v}),
        nodes,
        u16,
        st.integers(0, 255),
        st.integers(0, 2**40 - 1),
    ),
    st.builds(
        lambda n, s: ("heartbeat", {"node": n, "state": s}), nodes, st.sampled_from([0, 4, 5, 127])
    ),
    st.builds(
        lambda c, n: ("nmt", {"command": c, "node": n}),
        st.sampled_from([1, 2, 128, 129, 130]),
        st.integers(0, 127),
    ),
    st.builds(
        lambda n, srv, i, s, size, v: (
            "sdo",
            {
                "node": n,
                "to_server": srv,
                "sdo": "download" if srv else "upload_reply",
                "index": i,
                "subindex": s,
                "value": v % (1 << (8 * size)),
                "size": size,
            },
        ),
        nodes,
        st.booleans(),
        u16,
        st.integers(0, 255),
        st.integers(1, 4),
        st.integers(0, 2**32 - 1),
    ),
    st.builds(
        lambda n, srv, i, s, code: (
            "sdo",
            {
                "node": n,
                "to_server": srv,
                "sdo": "abort",
                "index": i,
                "subindex": s,
                "value": code,
                "size": 0,
            },
        ),
        nodes,
        st.booleans(),
        u16,
        st.integers(0, 255),
        st.integers(0, 2**32 - 1),
    ),
)


@settings(max_examples=3000, deadline=None)
@given(messages)
def test_decode_encode_round_trip(msg):
    kind, fields = msg
    fid, data = can_codec.encode(kind, **fields)
    assert can_codec.decode(fid, data, fd=False) == (kind, fields)


def _cxx(*args: str) -> dict:
    exe = project_binary("stewart-can-codec")
    r = subprocess.run([str(exe), *args], capture_output=True, text=True, timeout=30)
    assert r.returncode in (0, 1), r.stderr
    return json.loads(r.stdout)


CXX_CASES = [
    ("tpdo1", {"node": 3, "statusword": 0x0637, "position": -123456}),
    ("tpdo1", {"node": 6, "statusword": 0x0008, "position": 2**31 - 1}),
    ("rpdo1", {"node": 1, "controlword": 0x000F, "target_force": -2345}),
    ("tpdo2", {"node": 5, "velocity": -987654, "force": 1200}),
    ("sync", {"counter": 240}),
    ("heartbeat", {"node": 4, "state": 5}),
    ("emcy", {"node": 2, "error_code": 0x8130, "error_register": 0x81, "vendor": 0x0504030201}),
    ("nmt", {"command": 0x82, "node": 0}),
]


@pytest.mark.parametrize("kind, fields", CXX_CASES, ids=lambda x: x if isinstance(x, str) else "")
def test_cantools_decodes_frames_made_by_the_cxx_encoder(kind, fields):
    args = ["encode", kind, *(f"{k}={v}" for k, v in fields.items())]
    out = _cxx(*args)
    data = bytes.fromhex(out["data"])
    msg = can_codec.database().get_message_by_frame_id(out["id"])
    raw = msg.decode(data, scaling=False, decode_choices=False)
    assert can_codec.decode(out["id"], data) == (kind, fields)
    assert len(data) == msg.length
    # Scaled DBC view: the position signal is in metres at 0.1 um per increment.
    if kind == "tpdo1":
        scaled = msg.decode(data)
        assert scaled["position_actual"] == pytest.approx(fields["position"] * 1e-7)
        assert raw["statusword"] == fields["statusword"]


@pytest.mark.parametrize("kind, fields", CXX_CASES, ids=lambda x: x if isinstance(x, str) else "")
def test_cxx_decodes_frames_made_by_the_python_encoder(kind, fields):
    fid, data = can_codec.encode(kind, **fields)
    out = _cxx("decode", hex(fid), data.hex() or "-")
    assert out.pop("kind") == kind
    assert out == fields


def test_cxx_codec_reports_errors_as_json():
    assert _cxx("decode", "0x183", "2700")["error"] == "wrong length"
    assert _cxx("decode", "0x183", "2700fbffffff", "--rtr")["error"] == "remote (RTR) frame"
    assert _cxx("decode", "0x123", "00")["error"] == "unknown COB-ID"


def test_python_encoder_refuses_out_of_range_fields():
    with pytest.raises(can_codec.CodecError, match="out_of_range"):
        can_codec.encode("rpdo1", node=1, controlword=15, target_force=40000)
    with pytest.raises(can_codec.CodecError, match="bad_node"):
        can_codec.encode("tpdo1", node=0, statusword=0, position=0)
    with pytest.raises(can_codec.CodecError, match="out_of_range"):
        can_codec.encode("sync", counter=0)


def test_canopen_loads_the_eds_with_the_objects_of_the_spec():
    import canopen

    od = canopen.import_od(str(ROOT / "can_protocol" / "drive.eds"), node_id=4)
    for index in (
        0x1000,
        0x1017,
        0x1016,
        0x1006,
        0x6060,
        0x6061,
        0x6071,
        0x6076,
        0x6072,
        0x607D,
        0x6064,
        0x606C,
        0x6077,
        0x6041,
        0x6040,
        0x1400,
        0x1600,
        0x1800,
        0x1A00,
        0x1801,
        0x1A01,
    ):
        assert index in od, hex(index)
    # Power-on: the predefined connection set (PDO1-4 valid, event-driven), not the rig's
    # configuration, which the master writes by the CiA 301 procedure.
    for k in range(4):
        assert od[0x1400 + k][1].default == 0x204 + 0x100 * k  # $NODEID + 0x200 + 0x100 k
        assert od[0x1800 + k][1].default == 0x184 + 0x100 * k  # $NODEID + 0x180 + 0x100 k
        assert od[0x1400 + k][2].default == od[0x1800 + k][2].default == 255
    assert od[0x1A00][0].default == 1 and od[0x1A00][1].default == 0x60410010  # statusword
    assert od[0x1A01][2].default == 0x60640020  # position actual, 32 bits
    assert od[0x1601][2].default == 0x60710010  # target force, 16 bits
    assert od[0x6060].default == 10  # cyclic synchronous torque (force)
    assert od[0x6064].pdo_mappable and od[0x6071].pdo_mappable
    assert od[0x6041].access_type == "ro"


def test_busload_command_gives_the_spec_numbers(tmp_path):
    exe = project_binary("stewart-busload")
    r = subprocess.run(
        [str(exe), "--rate", "500", "--heartbeat-ms", "0"],
        capture_output=True,
        text=True,
        check=True,
    )
    out = json.loads(r.stdout)
    assert out["cycle_bits"] == 1325 and out["load_percent"] == pytest.approx(66.25)
    assert out["fits"] is True
    r = subprocess.run([str(exe), "--rate", "abc"], capture_output=True, text=True)
    assert r.returncode == 2 and "--rate: expects a number" in r.stderr
