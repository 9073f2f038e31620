"""HIL tests of the real-drives path, with vcan0 standing in for the user's can0 and a
`stewart-plant` that the test starts as "the user's drives" (the rig cannot start one):

- `drives probe` reads the drives' identity and scaling as their EDS and `--dump-od` give
  them, with SDO uploads only (no write, no NMT), and names a node that does not answer;
- `run --configure-only` leaves every drive operational and not enabled, and sends no
  controlword, SYNC or master heartbeat;
- `run --drives external` tracks and holds as `--drives plant` does: in lockstep the two give
  the same figures to the last digit, because they are the same cycles;
- a down interface is refused with its message.
"""

from __future__ import annotations

import json
import subprocess
import time
from pathlib import Path

import canopen
import pytest
from conftest import project_binary
from hil_fixtures import IFACE, read_all, rig_file
from stewart_hil.paths import ROOT
from stewart_hil.rig import guest

pytestmark = pytest.mark.hil

NODES = range(1, 7)
EDS = ROOT / "can_protocol" / "drive.eds"


def start_drives(processes, config: Path, mode: str = "realtime"):
    """The user's drives: stewart-plant on vcan0, started here, without plant truth on LCM (a
    real drive publishes none), ready once its six drives have booted."""
    plant = processes.start(
        "plant",
        [
            str(project_binary("stewart-plant")),
            "--can",
            IFACE,
            "--clock",
            mode,
            "--config",
            str(config),
        ],
    )
    deadline = time.monotonic() + 30
    while "6 drives on" not in plant.stderr():
        assert plant.proc.poll() is None, plant.stderr()
        assert time.monotonic() < deadline, plant.stderr()
        time.sleep(0.05)
    return plant


@pytest.fixture()
def guest_config(tmp_path: Path) -> Path:
    """The rig file with the guest's lockstep watchdog times (guest.GUEST_LOCKSTEP): a TCG guest
    freezes for up to a second, which wall-time SDO and heartbeat timeouts must outlast."""
    return rig_file(tmp_path / "cfg", **guest.GUEST_LOCKSTEP)


def test_probe_reads_identity_and_scaling_as_the_eds_gives_them(
    processes, monitor, tmp_path, stewart_hil_cli
):
    start_drives(processes, rig_file(tmp_path / "cfg"))
    read_all(monitor, quiet_s=0.05, max_s=0.3)  # boot-ups and heartbeats so far
    r = stewart_hil_cli(
        "drives",
        "probe",
        "--can",
        IFACE,
        "--json",
        "--rig-fragment",
        "--feed-unit-m",
        "1e-6",
        "--timeout",
        "1.0",
    )
    assert r.returncode == 0, r.stdout + r.stderr
    frames = read_all(monitor, quiet_s=0.2, max_s=3.0)
    lines = [ln for ln in r.stdout.splitlines() if ln.startswith("{")]
    probes = {p["node"]: p for p in map(json.loads, lines)}
    assert sorted(probes) == list(NODES)
    dumped = {
        (e["index"], e["sub"]): e["default"]
        for e in json.loads(
            subprocess.run(
                [str(project_binary("stewart-plant")), "--dump-od"],
                capture_output=True,
                text=True,
                check=True,
            ).stdout
        )
    }
    keys = {
        "device_type": (0x1000, 0),
        "vendor_id": (0x1018, 1),
        "product_code": (0x1018, 2),
        "revision": (0x1018, 3),
        "serial": (0x1018, 4),
        "supported_modes": (0x6502, 0),
        "mode_display": (0x6061, 0),
        "rated_torque_mN": (0x6076, 0),
        "max_torque_per_mille": (0x6072, 0),
        "position_limit_min": (0x607D, 1),
        "position_limit_max": (0x607D, 2),
        "encoder_increments": (0x608F, 1),
        "encoder_motor_revolutions": (0x608F, 2),
        "gear_motor_revolutions": (0x6091, 1),
        "gear_shaft_revolutions": (0x6091, 2),
        "feed": (0x6092, 1),
        "feed_shaft_revolutions": (0x6092, 2),
        "heartbeat_ms": (0x1017, 0),
    }
    for n, p in probes.items():
        od = canopen.import_od(str(EDS), node_id=n)
        assert p["answered"] and p["nmt"] == "pre-operational", p
        for key, (index, sub) in keys.items():
            var = od[index] if sub == 0 else od[index][sub]
            assert p[key] == var.default, (n, key, p[key], var.default)
            if n == 1:
                assert p[key] & 0xFFFFFFFF == dumped[(index, sub)], key
        # What this drive does not have is absent, not an error: strings and the old factor.
        assert {"0x1008:0", "0x1009:0", "0x100A:0", "0x6093:1", "0x6093:2"} <= set(p["absent"])
        assert not p["refused"], p["refused"]
    assert probes[3]["serial"] == 0x53480003
    # The rig fragment: the scaling the default rig file has (0.1 um, 500 N, 3000 per-mille).
    assert "encoder_resolution_m = 1e-07" in r.stdout and "rated_force_N = 500" in r.stdout
    assert "max_force_per_mille = 3000" in r.stdout and "MEASURE the leg length" in r.stdout
    # Read only: every frame to a drive is an SDO initiate upload (0x40), no NMT, no write.
    to_drives = [m for m in frames if 0x601 <= m.arbitration_id <= 0x606]
    assert to_drives and all(m.data[0] == 0x40 for m in to_drives), to_drives[:3]
    assert not [m for m in frames if m.arbitration_id == 0x000 or 0x200 < m.arbitration_id < 0x580]


def test_probe_names_a_node_that_does_not_answer(processes, tmp_path, stewart_hil_cli):
    start_drives(processes, rig_file(tmp_path / "cfg"))
    r = stewart_hil_cli("drives", "probe", "--can", IFACE, "--nodes", "5-7", "--timeout", "0.5")
    assert r.returncode == 1, r.stdout + r.stderr
    assert "node 7: no SDO answer to 0x1000:0 within 0.5 s" in r.stdout, r.stdout
    assert "Traceback" not in r.stderr


def configure_only(
    stewart_hil_cli, tmp_path: Path, *args: str
) -> tuple[subprocess.CompletedProcess, list]:
    """`stewart-hil run --drives external --configure-only` on vcan0: the run, its JSON lines."""
    cmd = ["run", "--can", IFACE, "--drives", "external", "--configure-only", *args]
    r = stewart_hil_cli(*cmd, "--out", str(tmp_path / "run"))
    return r, [json.loads(ln) for ln in r.stdout.splitlines() if ln.startswith("{")]


def test_configure_only_leaves_the_drives_operational_and_not_enabled(
    processes, monitor, tmp_path, stewart_hil_cli
):
    # The default consumer time (200 ms): the drives would react to a master heartbeat that
    # stopped, so staying operational after the run shows that none was ever sent.
    config = rig_file(tmp_path / "cfg", sdo_timeout_s="2.0")
    start_drives(processes, config)
    read_all(monitor, quiet_s=0.05, max_s=0.3)
    r, nodes = configure_only(stewart_hil_cli, tmp_path, "--config", str(config))
    assert r.returncode == 0, r.stdout + r.stderr
    assert [n["node"] for n in nodes] == list(NODES)
    for n in nodes:
        assert n["result"] == "configured" and n["nmt"] == "operational", n
        for row in n["rows"]:
            assert row["status"] in ("verified", "absent"), (n["node"], row)
            if row["status"] == "verified":
                mask = (1 << 32) - 1
                assert row["read_back"] & mask == row["written"] & mask, row
    time.sleep(1.0)  # five consumer times
    frames = read_all(monitor, quiet_s=0.3, max_s=3.0)
    ids = {m.arbitration_id for m in frames}
    # No SYNC, no RPDO (controlword), no master heartbeat, and no EMCY from any drive.
    assert not ids & {0x080, 0x77F, *range(0x201, 0x207), *range(0x081, 0x087)}, sorted(ids)
    # Every drive still operational by its heartbeat, and switch on disabled (0x6041).
    last = {
        m.arbitration_id - 0x700: m.data[0] for m in frames if 0x701 <= m.arbitration_id <= 0x706
    }
    assert last == dict.fromkeys(NODES, 0x05), last
    net = canopen.Network()
    net.connect(interface="socketcan", channel=IFACE)
    try:
        for n in NODES:
            node = net.add_node(n, str(EDS))
            node.sdo.RESPONSE_TIMEOUT = 2.0
            sw = node.sdo.upload(0x6041, 0)
            assert int.from_bytes(sw, "little") & 0x4F == 0x40, (n, sw.hex())  # switch on disabled
    finally:
        net.disconnect()


def test_configure_only_without_drives_names_the_missing_boot_ups(tmp_path, stewart_hil_cli):
    r, nodes = configure_only(stewart_hil_cli, tmp_path)
    assert r.returncode == 1, r.stdout + r.stderr
    assert "no boot-up from node(s) 1 2 3 4 5 6" in r.stderr, r.stderr
    assert [n["result"] for n in nodes] == ["no boot-up"] * 6


def run_summary(out: Path) -> dict:
    return json.loads((out / "summary.json").read_text())


FIGURES = (
    "cycles",
    "running_cycles",
    "rms_error_um",
    "max_error_um",
    "peak_force_N",
    "final_state",
    "reaction",
    "faults_seen",
)


@pytest.mark.parametrize("trajectory,duration", [("circle", "1.0"), ("hold", "0.5")])
def test_external_drives_give_the_figures_of_the_plant_run(
    processes, guest_config, tmp_path, lcm_url, stewart_hil_cli, trajectory, duration
):
    common = [
        "--clock",
        "lockstep",
        "--trajectory",
        trajectory,
        "--duration",
        duration,
        "--config",
        str(guest_config),
        "--no-plots",
    ]
    a = stewart_hil_cli(
        "run", "--can", IFACE, "--drives", "plant", *common, "--out", str(tmp_path / "a")
    )
    assert a.returncode == 0, a.stdout + a.stderr
    plant = start_drives(processes, guest_config, mode="lockstep")
    b = stewart_hil_cli(
        "run", "--can", IFACE, "--drives", "external", *common, "--out", str(tmp_path / "b")
    )
    processes.stop_all()
    assert b.returncode == 0, b.stdout + b.stderr + plant.stderr()
    sa, sb = run_summary(tmp_path / "a"), run_summary(tmp_path / "b")
    # Lockstep: the same cycles, so the same figures exactly.
    assert {k: sa[k] for k in FIGURES} == {k: sb[k] for k in FIGURES}
    assert sb["final_state"] == "stopped" and not sb["reaction"]
    assert sb["running_cycles"] >= float(duration) * 500
    # Without plant truth the report says where its platform comes from.
    assert sa["plant_truth_messages"] > 0 and sa["pose_source"] == "plant truth"
    assert sb["plant_truth_messages"] == 0 and sb["pose_source"].startswith("controller FK")
    assert "platform pose: controller FK (no plant truth)" in b.stdout
    assert "vcan0: vcan (no bitrate); drives: external" in b.stdout
    for name in ("rig.lcmlog", "controller.csv", "summary.md"):
        assert (tmp_path / "b" / name).stat().st_size > 0, name


def test_a_down_interface_is_refused(tmp_path, stewart_hil_cli):
    subprocess.run(["ip", "link", "add", "dev", "vcan9", "type", "vcan"], check=True)
    try:
        r = stewart_hil_cli("run", "--can", "vcan9", "--drives", "external")
        assert r.returncode == 2 and "vcan9 is down: `ip link set vcan9 up`" in r.stderr, r.stderr
        r = stewart_hil_cli("drives", "probe", "--can", "vcan9")
        assert r.returncode == 2 and "vcan9 is down" in r.stderr, r.stderr
    finally:
        subprocess.run(["ip", "link", "del", "dev", "vcan9"], check=False)
