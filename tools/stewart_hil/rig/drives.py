"""`stewart-hil drives probe | check`: bringing up real CiA 402 drives on the user's own bus.

probe reads, and only reads, each drive's identity, modes and scaling by SDO (the `canopen`
package as client), and its NMT state from its heartbeat; it sends no NMT command. check holds
a vendor's EDS or DCF against the SDO plan the master will write, row by row; the plan comes
from stewart-controller --print-plan (firmware/core's own table), never from a copy here.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from stewart_hil.errors import HilError
from stewart_hil.paths import binary, rig_settings
from stewart_hil.rig.interface import check_interface


class DrivesError(HilError):
    """A bring-up command that cannot run: names the file, interface or node, and why."""


def master_plan(config: Path | None = None) -> dict:
    """The master's SDO plan per node, the rig's bus and drive sections, as
    stewart-controller --print-plan gives them for `config` (default: the shipped rig file)."""
    cmd = [str(binary("stewart-controller")), "--print-plan"]
    if config:
        cmd += ["--config", str(config)]
    r = subprocess.run(cmd, capture_output=True, text=True, timeout=60, check=False)
    if r.returncode != 0:
        raise DrivesError(
            r.stderr.strip() or f"stewart-controller --print-plan exited {r.returncode}"
        )
    return json.loads(r.stdout)


# ----------------------------------------------------------------------------------------------
# probe

# What probe reads: (index, sub, key, kind) with kind "u" (unsigned), "s" (signed) or "str".
# The kinds fix the width from the profile (CiA 301 / CiA 402); an answer of another length
# is decoded by its own length.
PROBE_OBJECTS: list[tuple[int, int, str, str]] = [
    (0x1000, 0, "device_type", "u"),
    (0x1018, 1, "vendor_id", "u"),
    (0x1018, 2, "product_code", "u"),
    (0x1018, 3, "revision", "u"),
    (0x1018, 4, "serial", "u"),
    (0x1008, 0, "device_name", "str"),
    (0x1009, 0, "hardware_version", "str"),
    (0x100A, 0, "software_version", "str"),
    (0x1017, 0, "heartbeat_ms", "u"),
    (0x6502, 0, "supported_modes", "u"),
    (0x6060, 0, "mode", "s"),
    (0x6061, 0, "mode_display", "s"),
    (0x6076, 0, "rated_torque_mN", "u"),
    (0x6072, 0, "max_torque_per_mille", "u"),
    (0x607D, 1, "position_limit_min", "s"),
    (0x607D, 2, "position_limit_max", "s"),
    (0x608F, 1, "encoder_increments", "u"),
    (0x608F, 2, "encoder_motor_revolutions", "u"),
    (0x6091, 1, "gear_motor_revolutions", "u"),
    (0x6091, 2, "gear_shaft_revolutions", "u"),
    (0x6092, 1, "feed", "u"),
    (0x6092, 2, "feed_shaft_revolutions", "u"),
    (0x6093, 1, "position_factor_numerator", "u"),
    (0x6093, 2, "position_factor_feed_constant", "u"),
    (0x6064, 0, "position", "s"),
]
# Aborts that mean "this drive has no such object": read as absent, not as an error.
ABSENT_ABORTS = {0x06020000, 0x06090011}
NMT_STATES = {0x00: "boot-up", 0x04: "stopped", 0x05: "operational", 0x7F: "pre-operational"}
CST_BIT = 1 << 9  # 0x6502 bit 9: cyclic synchronous torque (mode 10)


@dataclass
class NodeProbe:
    node: int
    answered: bool = False
    values: dict[str, int | str] = field(default_factory=dict)
    absent: list[str] = field(default_factory=list)
    refused: dict[str, str] = field(default_factory=dict)  # key -> abort code and text
    nmt: str | None = None  # from the heartbeat; None: none seen
    error: str = ""  # why the node was not read (no answer within the timeout)

    def as_json(self) -> dict:
        return {
            "node": self.node,
            "answered": self.answered,
            "nmt": self.nmt,
            "error": self.error,
            **{k: v for k, v in self.values.items()},
            "absent": self.absent,
            "refused": self.refused,
        }


def _decode(data: bytes, kind: str) -> int | str:
    if kind == "str":
        return data.split(b"\0", 1)[0].decode("latin-1").strip()
    return int.from_bytes(data, "little", signed=kind == "s")


def parse_nodes(text: str) -> list[int]:
    """ "1-6" or "1,3,5" or "2" as node IDs 1..127; ValueError naming the bad part."""
    out: list[int] = []
    for part in text.split(","):
        a, _, b = part.strip().partition("-")
        lo, hi = int(a), int(b or a)
        if not 1 <= lo <= hi <= 127:
            raise ValueError(f"node range {part!r}: node IDs are 1..127")
        out += range(lo, hi + 1)
    return sorted(set(out))


def probe(
    iface: str,
    nodes: list[int],
    timeout_s: float = 0.5,
    bus: dict | None = None,
    heartbeat_wait_s: float | None = None,
) -> list[NodeProbe]:
    """Reads PROBE_OBJECTS of each node by SDO upload and its NMT state from its heartbeat.
    Writes nothing, sends no NMT. A node whose first upload gets no answer within `timeout_s`
    is reported as not answering, and not asked again. The heartbeat is waited for up to twice
    the node's 0x1017 (or `heartbeat_wait_s`)."""
    import canopen

    check_interface(iface, bus)
    net = canopen.Network()
    seen: dict[int, int] = {}
    lock = threading.Lock()

    def on_heartbeat(can_id: int, data: bytearray, _t: float) -> None:
        if data:
            with lock:
                seen[can_id - 0x700] = data[0] & 0x7F

    try:
        net.connect(interface="socketcan", channel=iface)
    except OSError as e:
        raise DrivesError(f"cannot open {iface} with python-can: {e}") from e
    try:
        for n in nodes:
            net.subscribe(0x700 + n, on_heartbeat)
        out = [_probe_node(net, n, timeout_s) for n in nodes]
        for p in out:
            hb = p.values.get("heartbeat_ms")
            wait = heartbeat_wait_s
            if wait is None:
                wait = 2 * int(hb) / 1000 + 0.05 if isinstance(hb, int) and hb > 0 else 0.0
            deadline = time.monotonic() + wait
            while time.monotonic() < deadline:
                with lock:
                    if p.node in seen:
                        break
                time.sleep(0.01)
            with lock:
                state = seen.get(p.node)
            if state is not None:
                p.nmt = NMT_STATES.get(state, f"0x{state:02X}")
    finally:
        net.disconnect()
    return out


def _probe_node(net: Any, n: int, timeout_s: float) -> NodeProbe:
    import canopen

    p = NodeProbe(n)
    # A remote node without an object dictionary: raw uploads, nothing sent on adding it.
    node = net.add_node(canopen.RemoteNode(n, canopen.ObjectDictionary()))
    client = node.sdo
    client.RESPONSE_TIMEOUT = timeout_s
    client.MAX_RETRIES = 1  # attempts, not retries (canopen: 0 retries for ever)
    for index, sub, key, kind in PROBE_OBJECTS:
        try:
            data = client.upload(index, sub)
        except canopen.SdoAbortedError as e:
            if e.code in ABSENT_ABORTS:
                p.absent.append(f"0x{index:04X}:{sub}")
            else:
                p.refused[key] = f"0x{e.code:08X} ({e})"
            p.answered = True
            continue
        except canopen.SdoCommunicationError as e:
            if not p.answered:
                p.error = (
                    f"node {n}: no SDO answer to 0x{index:04X}:{sub} within {timeout_s:g} s "
                    f"({e}): is it powered, on this bus, at this bitrate, with node ID {n}?"
                )
                return p
            p.refused[key] = f"no answer within {timeout_s:g} s"
            continue
        p.answered = True
        p.values[key] = _decode(data, kind)
    return p


def probe_table(probes: list[NodeProbe]) -> str:
    """One line per node: identity, NMT, modes, scaling; then the nodes that did not answer."""
    cols = [
        ("node", lambda p: str(p.node)),
        ("NMT", lambda p: p.nmt or "no heartbeat"),
        ("0x1000", lambda p: _hex(p.values.get("device_type"))),
        ("vendor", lambda p: _hex(p.values.get("vendor_id"))),
        ("product", lambda p: _hex(p.values.get("product_code"))),
        ("rev", lambda p: _hex(p.values.get("revision"))),
        ("serial", lambda p: _hex(p.values.get("serial"))),
        ("CST", lambda p: _cst(p)),
        ("0x6061", lambda p: str(p.values.get("mode_display", "-"))),
        ("0x6076 mN", lambda p: str(p.values.get("rated_torque_mN", "-"))),
        ("0x6072 ‰", lambda p: str(p.values.get("max_torque_per_mille", "-"))),
        ("0x607D", lambda p: _limits(p)),
        ("inc/rev", lambda p: str(p.values.get("encoder_increments", "-"))),
        ("feed/rev", lambda p: str(p.values.get("feed", "-"))),
        ("0x6064", lambda p: str(p.values.get("position", "-"))),
    ]
    rows = [[c[0] for c in cols]]
    rows += [[f(p) for _, f in cols] for p in probes if p.answered]
    widths = [max(len(r[i]) for r in rows) for i in range(len(cols))]
    lines = ["  ".join(v.ljust(w) for v, w in zip(r, widths, strict=True)) for r in rows]
    for p in probes:
        if p.answered:
            name = p.values.get("device_name")
            if name:
                lines.append(
                    f"node {p.node}: {name} hw {p.values.get('hardware_version', '-')}"
                    f" sw {p.values.get('software_version', '-')}"
                )
            if p.refused:
                lines.append(f"node {p.node}: refused {p.refused}")
        else:
            lines.append(f"not answering: {p.error}")
    return "\n".join(lines)


def _hex(v: object) -> str:
    return f"0x{v:08X}" if isinstance(v, int) else "-"


def _cst(p: NodeProbe) -> str:
    m = p.values.get("supported_modes")
    return "-" if not isinstance(m, int) else ("yes" if m & CST_BIT else "NO")


def _limits(p: NodeProbe) -> str:
    lo, hi = p.values.get("position_limit_min"), p.values.get("position_limit_max")
    return "-" if lo is None else f"{lo}..{hi}"


def rig_fragment(probes: list[NodeProbe], feed_unit_m: float | None = None) -> str:
    """The [drive] keys the probed values give (every node must agree), and what must still be
    measured, as rig-file TOML with comments."""
    ok = [p for p in probes if p.answered]
    if not ok:
        return "# no drive answered: nothing to derive"
    lines = ["# from stewart-hil drives probe: nodes " + ",".join(str(p.node) for p in ok)]

    def same(key: str) -> int | None:
        vals = {p.values.get(key) for p in ok}
        if len(vals) == 1 and isinstance(next(iter(vals)), int):
            return next(iter(vals))
        if len(vals) > 1:
            lines.append(f"# {key}: the nodes disagree ({sorted(map(str, vals))}): check each")
        return None

    lines.append("[drive]")
    rated = same("rated_torque_mN")
    if rated:
        lines.append(f"rated_force_N = {rated / 1000:g}   # 0x6076 {rated} mN (a linear drive)")
    else:
        lines.append("# rated_force_N: 0x6076 not read; from the data sheet")
    mx = same("max_torque_per_mille")
    if mx:
        lines.append(f"max_force_per_mille = {mx}   # 0x6072")
    inc, mrev = same("encoder_increments"), same("encoder_motor_revolutions")
    gm, gs = same("gear_motor_revolutions"), same("gear_shaft_revolutions")
    feed, frev = same("feed"), same("feed_shaft_revolutions")
    if inc and mrev and feed and frev:
        gear = (gm / gs) if gm and gs else 1.0
        per_feed_unit = (feed / frev) / (inc / mrev * gear)
        src = f"0x6092 {feed}/{frev}, 0x608F {inc}/{mrev}, 0x6091 {gm or 1}/{gs or 1}"
        if feed_unit_m:
            lines.append(
                f"encoder_resolution_m = {per_feed_unit * feed_unit_m:.6g}   # {src}, "
                f"feed unit {feed_unit_m:g} m"
            )
        else:
            lines.append(
                f"# encoder_resolution_m = {per_feed_unit:.6g} x (0x6092's feed unit in m): "
                f"{src}; give --feed-unit-m from the drive's manual"
            )
    else:
        lines.append(
            "# encoder_resolution_m: no factor group (0x608F, 0x6092) read; metres per "
            "increment of 0x6064 from the data sheet"
        )
    lines.append("[legs]")
    lines.append(
        "# zero_length_m: MEASURE the leg length at 0x6064 = 0 on each leg (docs/real-drives.md"
        " step 4); 0x6064 now: "
        + ", ".join(f"node {p.node} {p.values.get('position', '?')}" for p in ok)
    )
    for p in ok:
        m = p.values.get("supported_modes")
        if isinstance(m, int) and not m & CST_BIT:
            lines.append(f"# node {p.node}: 0x6502 = 0x{m:08X} has no CST (bit 9): not usable")
    return "\n".join(lines)


# ----------------------------------------------------------------------------------------------
# check

# The CiA 402 option codes the master writes: the values the profile defines (a drive may
# accept fewer; its EDS limits say which).
OPTION_CODES = {0x6007: (0, 3), 0x605A: (0, 8), 0x605E: (0, 4)}
WRITABLE = {"rw", "wo", "rww", "rwr"}
MAPPING = {0x1600: "RPDO", 0x1A00: "TPDO"}


@dataclass
class Verdict:
    row: int
    obj: str
    value: int
    ok: bool
    optional: bool  # the master skips the row on 0x06020000 (may_be_absent)
    why: str

    def line(self) -> str:
        mark = "ok  " if self.ok else ("skip" if self.optional else "FAIL")
        return f"{self.row:>3}  {self.obj:<9} {self.value:>#12x}  {mark}  {self.why}"


def load_eds(path: Path, node_id: int = 1) -> Any:
    """The EDS or DCF at `path`, parsed by the canopen package; DrivesError naming the file."""
    import canopen

    if not path.is_file():
        raise DrivesError(f"{path}: no such EDS/DCF file")
    try:
        return canopen.import_od(str(path), node_id=node_id)
    except Exception as e:  # the parser raises many kinds on a broken file
        raise DrivesError(f"{path}: not a readable EDS/DCF ({type(e).__name__}: {e})") from e


def _var(od: Any, index: int, sub: int) -> Any:
    import canopen

    obj = od.get(index)
    if obj is None:
        return None
    if isinstance(obj, canopen.objectdictionary.ODVariable):
        return obj if sub == 0 else None
    try:
        return obj[sub]
    except KeyError:
        return None


def _signed(value: int, size: int) -> int:
    bits = 8 * size
    return value - (1 << bits) if value & (1 << (bits - 1)) else value


def _is_signed(var: Any) -> bool:
    import canopen.objectdictionary as od

    return var.data_type in (od.INTEGER8, od.INTEGER16, od.INTEGER32)


def check_rows(od: Any, rows: list[dict]) -> list[Verdict]:
    """Each plan row held against the EDS `od`: exists, writable, type, limits, option codes,
    CST in 0x6502, mappable entries and room in the mapping."""
    out = []
    for r in rows:
        index, sub, value, size = r["index"], r["sub"], r["value"], r["size"]
        obj = r["object"]
        v = Verdict(r["row"], obj, value, True, bool(r["may_be_absent"]), "")
        var = _var(od, index, sub)
        if var is None:
            v.ok = False
            v.why = f"{obj} is not in the EDS" + (
                "; the master skips this row (0x06020000)" if v.optional else ""
            )
            out.append(v)
            continue
        v.optional = False
        problems = []
        if var.access_type not in WRITABLE:
            problems.append(f"not writable (AccessType={var.access_type})")
        bits = len(var)
        if bits != 8 * size:
            problems.append(
                f"data type 0x{var.data_type:04X} is {bits} bit, the master writes {8 * size}"
            )
        shown = _signed(value, size) if _is_signed(var) else value
        lo, hi = var.min, var.max
        what = f"option code {shown} not offered:" if index in OPTION_CODES else f"{shown}"
        if lo is not None and shown < lo:
            problems.append(f"{what} below LowLimit {lo}")
        if hi is not None and shown > hi:
            problems.append(f"{what} above HighLimit {hi}")
        if index in OPTION_CODES:
            a, b = OPTION_CODES[index]
            if not a <= shown <= b:
                problems.append(f"option code {shown} outside CiA 402's {a}..{b}")
        if index == 0x6060 and shown == 10:
            problems += _cst_problems(od)
        if index in MAPPING and sub > 0:
            problems += _entry_problems(od, index, value)
        if index in MAPPING and sub == 0:
            room = sum(1 for s in range(1, 0x41) if _var(od, index, s) is not None)
            if value > room:
                problems.append(f"{value} entries, the EDS's mapping has room for {room}")
        v.ok = not problems
        v.why = "; ".join(problems) or _ok_text(index, sub, shown)
        out.append(v)
    return out


def _ok_text(index: int, sub: int, shown: int) -> str:
    if index in MAPPING and sub > 0:
        return "mappable, length matches"
    if index == 0x6060:
        return "CST in 0x6502"
    return "exists, writable, type and limits match"


def _cst_problems(od: Any) -> list[str]:
    var = _var(od, 0x6502, 0)
    if var is None:
        return ["0x6502 (supported drive modes) is not in the EDS: CST cannot be confirmed"]
    modes = var.default
    if modes is None:
        return ["0x6502 has no DefaultValue in the EDS: CST cannot be confirmed"]
    if not modes & CST_BIT:
        return [f"0x6502 = 0x{modes:08X} has no bit 9: the drive has no cyclic synchronous torque"]
    return []


def _entry_problems(od: Any, map_index: int, entry: int) -> list[str]:
    idx, sub, bits = entry >> 16, (entry >> 8) & 0xFF, entry & 0xFF
    mapped = _var(od, idx, sub)
    what = f"mapped object 0x{idx:04X}:{sub}"
    if mapped is None:
        return [f"{what} is not in the EDS"]
    problems = []
    if not mapped.pdo_mappable:
        problems.append(f"{what} is not PDO-mappable (PDOMapping=0)")
    if len(mapped) != bits:
        problems.append(f"{what} is {len(mapped)} bit, the entry says {bits}")
    acc = mapped.access_type
    if MAPPING[map_index] == "RPDO" and acc not in WRITABLE:
        problems.append(f"{what} is not writable ({acc}): an RPDO cannot carry it")
    return problems


def check(eds: Path, config: Path | None = None, dcf_dir: Path | None = None) -> tuple[bool, str]:
    """Every row of node 1's plan (the rows differ between nodes only in values: COB-IDs and
    limits, which are checked for every node) against `eds`; (all required rows pass, text).
    `dcf_dir`: one DCF per node, the EDS with the plan's values as ParameterValue."""
    plan = master_plan(config)
    lines = [f"{eds}: the master's plan ({len(plan['nodes'][0]['rows'])} rows per node)"]
    lines.append("row  object           value  verdict")
    ok = True
    failed_nodes: dict[int, list[int]] = {}
    for node in plan["nodes"]:
        verdicts = check_rows(load_eds(eds, node["node"]), node["rows"])
        bad = [v.row for v in verdicts if not v.ok and not v.optional]
        if bad:
            failed_nodes[node["node"]] = bad
        if node["node"] == 1:
            lines += [v.line() for v in verdicts]
    for n, rows in failed_nodes.items():
        ok = False
        if n != 1:
            lines.append(f"node {n}: rows {', '.join(map(str, rows))} fail with its values")
    lines.append("verdict: every required row passes" if ok else "verdict: REFUSED")
    if dcf_dir:
        paths = write_dcfs(eds, plan, dcf_dir)
        lines.append(f"DCF per node: {', '.join(str(p) for p in paths)}")
    return ok, "\n".join(lines)


def write_dcfs(eds: Path, plan: dict, out: Path) -> list[Path]:
    """node<N>.dcf for each node of `plan`: the EDS with the plan's values and the node ID."""
    import canopen

    out.mkdir(parents=True, exist_ok=True)
    paths = []
    for node in plan["nodes"]:
        n = node["node"]
        od = load_eds(eds, n)
        od.node_id = n
        od.bitrate = int(plan["bus"]["nominal_bitrate_bps"])
        # The final value of each object: the last row that writes it (e.g. 0x1600:0 = 2).
        for r in node["rows"]:
            var = _var(od, r["index"], r["sub"])
            if var is not None:
                v = r["value"]
                var.value = _signed(v, r["size"]) if _is_signed(var) else v
        path = out / f"node{n}.dcf"
        canopen.export_od(od, str(path), doc_type="dcf")
        paths.append(path)
    return paths


def run_drives(a: argparse.Namespace) -> int:
    """`stewart-hil drives probe | check` from parsed arguments; the exit code."""
    if a.drives_command == "probe":
        try:
            nodes = parse_nodes(a.nodes)
        except ValueError as e:
            raise DrivesError(f"--nodes {a.nodes}: {e}") from e
        bus = rig_settings(a.config)["resolved"]["bus"] if a.config else None
        probes = probe(a.can, nodes, a.timeout, bus)
        if a.json:
            for p in probes:
                print(json.dumps(p.as_json()))
        else:
            print(probe_table(probes))
        if a.rig_fragment:
            print(rig_fragment(probes, a.feed_unit_m))
        return 0 if all(p.answered for p in probes) else 1
    ok, text = check(a.eds, a.config, a.dcf)
    print(text)
    return 0 if ok else 1
