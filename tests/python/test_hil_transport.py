"""HIL: the C++ SocketCAN transport on real vcan (classic and FD round trips, kernel filters,
injected error frames, ENETDOWN mid-run, a receive-buffer overrun counted as drops), plus a
python-can peer exchanging frames made by the codec."""

from __future__ import annotations

import json
import subprocess
import time

import pytest
from conftest import project_binary
from hil_fixtures import IFACE
from stewart_hil.logs import can_codec


@pytest.mark.hil
def test_cxx_socketcan_transport_on_vcan(tmp_path):
    exe = project_binary("socketcan_vcan_test")
    xml = tmp_path / "vcan.xml"
    r = subprocess.run(
        [str(exe), f"--gtest_output=xml:{xml}"], capture_output=True, text=True, timeout=300
    )
    print(r.stdout[-4000:])
    assert r.returncode == 0, r.stdout[-4000:] + r.stderr[-2000:]
    text = xml.read_text()
    assert 'tests="7"' in text and 'failures="0"' in text and 'disabled="0"' in text
    assert "skipped" not in r.stdout.lower() or "0 tests skipped" in r.stdout.lower()


@pytest.mark.hil
def test_python_can_peer_speaks_the_codec(can_bus):
    import can

    codec = project_binary("stewart-can-codec")
    fid, data = can_codec.encode("rpdo1", node=2, controlword=0x0F, target_force=-777)
    candump = subprocess.Popen(
        ["candump", "-L", "-n", "1", f"{IFACE},202:7FF"], stdout=subprocess.PIPE, text=True
    )
    time.sleep(0.3)
    can_bus.send(can.Message(arbitration_id=fid, data=data, is_extended_id=False))
    out, _ = candump.communicate(timeout=10)
    # candump -L: "(time) vcan0 202#0F0017FD"
    frame = out.split()[-1]
    assert frame == f"{fid:03X}#{data.hex().upper()}"
    r = subprocess.run(
        [str(codec), "decode", hex(fid), data.hex()], capture_output=True, text=True, check=True
    )
    assert json.loads(r.stdout)["target_force"] == -777
