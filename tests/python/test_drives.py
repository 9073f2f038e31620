"""`stewart-hil drives check` against the plant's own EDS and against EDS variants that break
one CiA 301/402 requirement each, the DCFs it writes, and the CAN interface checks that `run`
and `probe` make before sending anything (the bus-side tests: test_hil_drives.py)."""

from __future__ import annotations

import json
import re
import subprocess
import sys
from pathlib import Path

import canopen
import pytest
from stewart_hil.paths import ROOT
from stewart_hil.rig import drives, interface

EDS = ROOT / "can_protocol" / "drive.eds"


def stewart_hil(*args: str) -> subprocess.CompletedProcess[str]:
    cmd = [sys.executable, "-m", "stewart_hil.cli", *args]
    return subprocess.run(cmd, capture_output=True, text=True, timeout=120)


def set_key(text: str, section: str, key: str, value: str | None) -> str:
    """`text` (an EDS) with `key` of [section] set to `value` (added if missing; None: the
    whole section removed)."""
    m = re.search(rf"^\[{section}\]\n(.*?)(?=^\[|\Z)", text, flags=re.M | re.S)
    assert m, section
    body = m.group(1)
    if value is None:
        return text[: m.start()] + text[m.end() :]
    if re.search(rf"^{key}=", body, flags=re.M):
        body = re.sub(rf"^{key}=.*$", f"{key}={value}", body, flags=re.M)
    else:
        body = f"{key}={value}\n" + body
    return text[: m.start(1)] + body + text[m.end(1) :]


def remove_object(text: str, index: str) -> str:
    """`text` without object `index`: its section, its sub-index sections and its list line."""
    text = re.sub(rf"^\[{index}(sub[0-9A-Fa-f]+)?\]\n.*?(?=^\[|\Z)", "", text, flags=re.M | re.S)
    return re.sub(rf"^\d+=0x{index}\n", "", text, flags=re.M)


def no_cst(t: str) -> str:
    return set_key(t, "6502", "DefaultValue", "0x00000080")  # csp only (bit 7)


def one_entry_mapping(t: str) -> str:
    # RPDO1's mapping record with a single entry sub-index (CiA 301 allows 1..64).
    for sub in (2, 3, 4):
        t = set_key(t, f"1600sub{sub}", "", None)
    return set_key(t, "1600", "SubNumber", "2")


def max_torque_read_only(t: str) -> str:
    return set_key(t, "6072", "AccessType", "ro")


def quick_stop_option_without_2(t: str) -> str:
    # A drive whose quick stop option code supports only 0 and 1 (CiA 402: 0..8 defined).
    return set_key(t, "605A", "HighLimit", "1")


def rpdo_mapping_not_writable(t: str) -> str:
    # A drive with a fixed RPDO1 mapping: every sub-index of 0x1600 read-only.
    for sub in range(5):
        t = set_key(t, f"1600sub{sub}", "AccessType", "ro")
    return t


VARIANTS = {
    # name: (edit, the first row that must fail, what its verdict names)
    "no CST in 0x6502": (no_cst, 1, "no bit 9"),
    "a mapping of one entry": (one_entry_mapping, 17, "0x1600:2 is not in the EDS"),
    "0x6072 read-only": (max_torque_read_only, 10, "not writable"),
    "0x605A without 2": (quick_stop_option_without_2, 6, "above HighLimit 1"),
    "0x1600 not writable": (rpdo_mapping_not_writable, 15, "not writable"),
}


def verdicts(eds: Path) -> list[drives.Verdict]:
    plan = drives.master_plan()
    return drives.check_rows(drives.load_eds(eds, 1), plan["nodes"][0]["rows"])


def test_check_passes_the_plants_own_eds_and_writes_a_dcf_per_node(tmp_path: Path) -> None:
    r = stewart_hil("drives", "check", "--eds", str(EDS), "--dcf", str(tmp_path))
    assert r.returncode == 0, r.stdout + r.stderr
    assert "verdict: every required row passes" in r.stdout
    plan = drives.master_plan()
    rows = plan["nodes"][0]["rows"]
    # One verdict line per plan row, numbered as the plan (docs/real-drives.md's table).
    for row in rows:
        assert re.search(
            rf"^\s*{row['row']}\s+{re.escape(row['object'])}\s.*\bok\b", r.stdout, re.M
        )
    for node in plan["nodes"]:
        dcf = tmp_path / f"node{node['node']}.dcf"
        od = canopen.import_od(str(dcf))
        assert od.node_id == node["node"]
        final = {(x["index"], x["sub"]): x["value"] for x in node["rows"]}  # the last write wins
        for (index, sub), value in final.items():
            var = od[index] if sub == 0 and not hasattr(od[index], "subindices") else od[index][sub]
            got = var.value & ((1 << len(var)) - 1)
            assert got == value, f"node {node['node']} 0x{index:04X}:{sub}"


def test_the_plan_is_the_controllers_and_names_every_row() -> None:
    plan = drives.master_plan()
    assert [n["node"] for n in plan["nodes"]] == [1, 2, 3, 4, 5, 6]
    rows = plan["nodes"][2]["rows"]
    assert [r["row"] for r in rows] == list(range(1, len(rows) + 1))
    assert rows[0]["object"] == "0x6060:0" and rows[0]["value"] == 10
    # Node-specific values: node 3's RPDO1 COB-ID, invalid then valid.
    assert rows[12]["value"] == 0x80000203 and rows[18]["value"] == 0x203
    assert plan["bus"]["nominal_bitrate_bps"] == 1000000


@pytest.mark.parametrize("name", list(VARIANTS))
def test_check_fails_each_variant_on_its_row(tmp_path: Path, name: str) -> None:
    edit, row, why = VARIANTS[name]
    eds = tmp_path / "vendor.eds"
    eds.write_text(edit(EDS.read_text()))
    failed = [v for v in verdicts(eds) if not v.ok and not v.optional]
    assert failed, name
    assert failed[0].row == row, [(v.row, v.why) for v in failed]
    assert why in failed[0].why, failed[0].why
    r = stewart_hil("drives", "check", "--eds", str(eds))
    assert r.returncode == 1, r.stdout + r.stderr
    assert re.search(rf"^\s*{row}\s.*FAIL.*{re.escape(why)}", r.stdout, re.M), r.stdout
    assert "verdict: REFUSED" in r.stdout


def test_rows_the_master_may_skip_are_marked_not_failed(tmp_path: Path) -> None:
    eds = tmp_path / "three-pdos.eds"
    eds.write_text(remove_object(EDS.read_text(), "1403"))
    v = {x.row: x for x in verdicts(eds)}
    assert not v[22].ok and v[22].optional and "skips" in v[22].why
    r = stewart_hil("drives", "check", "--eds", str(eds))
    assert r.returncode == 0 and re.search(r"^\s*22\s.*skip", r.stdout, re.M), r.stdout


def test_check_refuses_a_missing_or_broken_file(tmp_path: Path) -> None:
    r = stewart_hil("drives", "check", "--eds", str(tmp_path / "none.eds"))
    assert r.returncode == 2 and "none.eds: no such EDS/DCF file" in r.stderr
    bad = tmp_path / "bad.eds"
    bad.write_text("[1000]\nParameterName=x\nObjectType=0x7\nDataType=zz\n")
    r = stewart_hil("drives", "check", "--eds", str(bad))
    assert r.returncode == 2 and "bad.eds" in r.stderr and "Traceback" not in r.stderr


# ---- the interface check, on the kernel's own description of links (ip -details -json) -----

# What `ip -details -json link show can0` prints for a CAN controller (iproute2's format:
# linkinfo.info_data with bittiming, data_bittiming and ctrlmode).
CAN0 = {
    "ifname": "can0",
    "flags": ["NOARP", "UP", "LOWER_UP", "ECHO"],
    "link_type": "can",
    "linkinfo": {
        "info_kind": "can",
        "info_data": {
            "ctrlmode": [],
            "state": "ERROR-ACTIVE",
            "restart_ms": 100,
            "bittiming": {"bitrate": 500000, "sample_point": "0.875"},
        },
    },
}
BUS = {"interface": "can0", "kind": "classic", "nominal_bitrate_bps": 1000000}


def fake_ip(monkeypatch: pytest.MonkeyPatch, link: dict | None) -> None:
    def run(cmd: list[str], **_kw: object) -> subprocess.CompletedProcess[str]:
        if link is None:
            return subprocess.CompletedProcess(cmd, 1, "", 'Device "can0" does not exist.\n')
        return subprocess.CompletedProcess(cmd, 0, json.dumps([link]), "")

    monkeypatch.setattr(interface.subprocess, "run", run)


def test_interface_refusals_name_the_interface_and_the_fix(monkeypatch: pytest.MonkeyPatch) -> None:
    fake_ip(monkeypatch, CAN0)
    with pytest.raises(interface.InterfaceError, match=r"can0 runs at 500000 bit/s.*1000000"):
        interface.check_interface("can0", BUS)
    assert interface.check_interface("can0", {**BUS, "nominal_bitrate_bps": 500000}).up
    down = {**CAN0, "flags": ["NOARP", "ECHO"]}
    fake_ip(monkeypatch, down)
    with pytest.raises(interface.InterfaceError, match="can0 is down: `ip link set can0 up`"):
        interface.check_interface("can0", BUS)
    fd_bus = {**BUS, "kind": "fd", "nominal_bitrate_bps": 500000, "data_bitrate_bps": 2000000}
    fake_ip(monkeypatch, CAN0)
    with pytest.raises(interface.InterfaceError, match="CAN FD with a data bitrate of 2000000"):
        interface.check_interface("can0", fd_bus)
    eth = {"ifname": "eth0", "flags": ["UP"], "link_type": "ether", "linkinfo": {}}
    fake_ip(monkeypatch, eth)
    with pytest.raises(interface.InterfaceError, match="not a CAN interface"):
        interface.check_interface("eth0", BUS)
    fake_ip(monkeypatch, None)
    with pytest.raises(interface.InterfaceError, match="can0 does not exist"):
        interface.check_interface("can0", BUS)


def test_run_and_probe_refuse_what_is_not_a_can_interface() -> None:
    for args in (
        ("run", "--can", "nosuchcan7", "--drives", "external"),
        ("drives", "probe", "--can", "nosuchcan7"),
        ("run", "--can", "lo", "--drives", "external"),
    ):
        r = stewart_hil(*args)
        assert r.returncode == 2, (args, r.stdout, r.stderr)
        assert "Traceback" not in r.stderr
        assert ("nosuchcan7 does not exist" in r.stderr) or ("lo is not a CAN" in r.stderr)
