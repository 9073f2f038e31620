"""The generated LCM types: Python decodes what the C++ side encodes (same fingerprints, same
fields), and a Python round trip through lcm's in-process memq provider (no network at all)."""

from __future__ import annotations

import json
import subprocess

import pytest
from conftest import project_binary
from stewart_hil.paths import MissingBinaryError, import_lcm_types


@pytest.fixture(scope="module")
def types():
    try:
        return import_lcm_types()
    except MissingBinaryError as e:
        pytest.fail(str(e))


@pytest.fixture(scope="module")
def cxx_samples() -> dict:
    r = subprocess.run(
        [str(project_binary("stewart-lcm-info"))], capture_output=True, text=True, check=True
    )
    return json.loads(r.stdout)


def test_python_decodes_the_cxx_encoding(types, cxx_samples):
    frame = types.can_frame_t.decode(bytes.fromhex(cxx_samples["can_frame_t"]["sample"]))
    assert (frame.utime, frame.seq, frame.id, frame.len) == (1234567, 42, 0x183, 6)
    assert frame.kernel_timestamp_ns == 1765600000123456789
    assert bytes(frame.data) == bytes.fromhex("2700fbffffff")
    batch = types.can_batch_t.decode(bytes.fromhex(cxx_samples["can_batch_t"]["sample"]))
    assert batch.n == 2 and batch.kernel_drops == 3 and [f.seq for f in batch.frames] == [42, 43]
    status = types.controller_status_t.decode(
        bytes.fromhex(cxx_samples["controller_status_t"]["sample"])
    )
    assert status.cycle == 500 and status.force_cmd_n[2] == -1172.5 and status.overruns == 2
    assert status.statusword[1] == 0x0027 and status.wakeup_latency_ns == 12345
    assert status.force_per_mille[4] == -2345
    truth = types.plant_truth_t.decode(bytes.fromhex(cxx_samples["plant_truth_t"]["sample"]))
    assert truth.t_s == 1.5 and truth.pose_m_rad[2] == 0.395 and truth.drive_state[5] == 4
    assert truth.sync_utime == 1499990
    # Same fingerprint on both sides (the first 8 bytes of every encoding).
    for name in cxx_samples:
        py_hash = getattr(types, name)._get_packed_fingerprint().hex()
        assert py_hash == cxx_samples[name]["hash"], name


def test_python_encoding_equals_the_cxx_encoding(types, cxx_samples):
    f = types.can_frame_t()
    f.utime, f.seq, f.kernel_timestamp_ns = 1234567, 42, 1765600000123456789
    f.id, f.flags, f.len = 0x183, 0, 6
    f.data = bytes.fromhex("2700fbffffff")
    assert f.encode().hex() == cxx_samples["can_frame_t"]["sample"]


def test_memq_round_trip(types):
    import lcm

    lc = lcm.LCM("memq://")
    got = []
    lc.subscribe("STEWART_CAN", lambda _ch, data: got.append(types.can_frame_t.decode(data)))
    f = types.can_frame_t()
    f.id, f.len, f.data = 0x080, 1, b"\x07"
    lc.publish("STEWART_CAN", f.encode())
    lc.handle_timeout(100)
    assert len(got) == 1 and got[0].id == 0x080 and bytes(got[0].data) == b"\x07"
