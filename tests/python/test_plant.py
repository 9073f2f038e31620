"""stewart-plant outside the bus: its object dictionary equals can_protocol/drive.eds (read with
the `canopen` package), and bad input (interface, config, scenario, flags) is refused with a
message that names what, where and why."""

from __future__ import annotations

import json
import subprocess
from pathlib import Path

import canopen
import pytest
from conftest import project_binary
from stewart_hil.paths import CONFIG_DIR, ROOT

EDS = ROOT / "can_protocol" / "drive.eds"
ACCESS = {"ro": "ro", "rw": "rw", "rww": "rww", "const": "ro"}


def run_plant(*args: str) -> subprocess.CompletedProcess[str]:
    plant = project_binary("stewart-plant")
    return subprocess.run([str(plant), *args], capture_output=True, text=True, timeout=60)


def eds_variables() -> dict[tuple[int, int], canopen.objectdictionary.ODVariable]:
    od = canopen.import_od(str(EDS), node_id=1)
    out = {}
    for obj in od.values():
        if isinstance(obj, canopen.objectdictionary.ODVariable):
            out[(obj.index, 0)] = obj
        else:
            for sub in obj.values():
                out[(obj.index, sub.subindex)] = sub
    return out


def test_object_dictionary_matches_the_eds() -> None:
    r = run_plant("--dump-od")
    assert r.returncode == 0, r.stderr
    dumped = {(e["index"], e["sub"]): e for e in json.loads(r.stdout)}
    eds = eds_variables()
    assert set(dumped) == set(eds), (
        f"only in the plant: {sorted(set(dumped) - set(eds))}; "
        f"only in the EDS: {sorted(set(eds) - set(dumped))}"
    )
    for key, var in eds.items():
        d = dumped[key]
        where = f"0x{key[0]:04X}:{key[1]}"
        assert d["default"] == (var.default or 0) & 0xFFFFFFFF, where
        assert d["access"] == ACCESS[var.access_type], where
        assert d["size"] * 8 == len(var), where
        assert d["pdo_mappable"] == bool(var.pdo_mappable), where
        signed = var.data_type in (
            canopen.objectdictionary.INTEGER8,
            canopen.objectdictionary.INTEGER16,
            canopen.objectdictionary.INTEGER32,
        )
        assert d["signed"] == signed, where
    # (test_can_codec.py checks that the EDS holds the minimum set of objects.)


def test_missing_interface_is_a_clear_error() -> None:
    r = run_plant("--can", "nosuchcan7")
    assert r.returncode == 2
    assert "nosuchcan7" in r.stderr and "error" in r.stderr, r.stderr
    assert "Traceback" not in r.stderr and "terminate called" not in r.stderr


def test_broken_config_and_scenario_name_the_key(tmp_path: Path) -> None:
    rig = (CONFIG_DIR / "rig.toml").read_text()
    (tmp_path / "paper.toml").write_text((CONFIG_DIR / "paper.toml").read_text())
    bad = tmp_path / "rig.toml"
    bad.write_text(rig.replace('mode = "realtime"', 'mode = "sometimes"'))
    r = run_plant("--config", str(bad), "--can", "vcan0")
    assert r.returncode == 2
    assert "plant.mode" in r.stderr and str(bad) in r.stderr, r.stderr
    sc = tmp_path / "scenario.toml"
    sc.write_text('[[event]]\nat_s = 0.5\nkind = "wrench"\nforce_N = [0, 0]\n')
    r = run_plant("--scenario", str(sc), "--can", "vcan0")
    assert r.returncode == 2
    assert "event[0].force_N" in r.stderr and "array of 3" in r.stderr, r.stderr


@pytest.mark.parametrize(
    ("args", "needle"),
    [(["--clock", "fast"], "--clock"), (["--wall-limit", "-1"], "--wall-limit"), (["--x"], "--x")],
)
def test_bad_flags_are_refused(args: list[str], needle: str) -> None:
    r = run_plant(*args)
    assert r.returncode == 2
    assert needle in r.stderr, r.stderr
