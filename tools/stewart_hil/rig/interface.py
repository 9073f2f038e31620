"""The CAN interface a command is pointed at, checked before anything is sent on it.

`check_interface` reads the link from the kernel (`ip -details -json link show`, netlink) and
refuses, naming the interface and the reason, one that does not exist, is down, is not a CAN
device, or runs at another bitrate than the rig file's `bus` section says. vcan has no bitrate:
it is accepted as it is, and said so.
"""

from __future__ import annotations

import json
import shutil
import subprocess
from dataclasses import dataclass

from stewart_hil.errors import HilError


class InterfaceError(HilError):
    """The interface cannot carry the rig's bus: says which one and why (exit code 2)."""


@dataclass
class Link:
    name: str
    kind: str  # "can" (a CAN controller), "vcan", or another link kind
    up: bool
    bitrate_bps: int | None  # the nominal (arbitration) bitrate; None: vcan or unknown
    data_bitrate_bps: int | None  # CAN FD data phase; None: not configured
    fd: bool
    state: str | None  # the controller's state (ERROR-ACTIVE, BUS-OFF, ...), None for vcan

    def describe(self) -> str:
        if self.kind == "vcan":
            return f"{self.name}: vcan (no bitrate)"
        rate = f"{self.bitrate_bps} bit/s" if self.bitrate_bps else "no bitrate set"
        if self.fd:
            rate += f", FD data {self.data_bitrate_bps} bit/s"
        return f"{self.name}: CAN, {rate}, {self.state or 'state unknown'}"


def read_link(name: str) -> Link:
    """The link `name` as the kernel reports it; InterfaceError if it does not exist."""
    ip = shutil.which("ip")
    if ip is None:
        raise InterfaceError(
            "cannot check the CAN interface: the `ip` command (iproute2) is not installed "
            "(apt install iproute2)"
        )
    r = subprocess.run(
        [ip, "-details", "-json", "link", "show", "dev", name],
        capture_output=True,
        text=True,
        timeout=10,
        check=False,
    )
    if r.returncode != 0:
        why = r.stderr.strip() or f"ip exited {r.returncode}"
        raise InterfaceError(f"CAN interface {name} does not exist ({why}); `ip link` lists them")
    try:
        (info,) = json.loads(r.stdout)
    except ValueError as e:
        raise InterfaceError(f"cannot read `ip -details -json link show {name}`: {e}") from e
    linkinfo = info.get("linkinfo", {})
    data = linkinfo.get("info_data", {})
    kind = linkinfo.get("info_kind") or info.get("link_type", "?")
    if info.get("link_type") == "can" and kind not in ("vcan", "vxcan"):
        kind = "can"
    bt = data.get("bittiming", {})
    dbt = data.get("data_bittiming", {})
    return Link(
        name=name,
        kind=kind,
        up="UP" in info.get("flags", []),
        bitrate_bps=bt.get("bitrate"),
        data_bitrate_bps=dbt.get("bitrate"),
        fd="FD" in data.get("ctrlmode", []),
        state=data.get("state"),
    )


def check_interface(name: str, bus: dict | None = None) -> Link:
    """The link `name`, refused (InterfaceError) when it does not exist, is down, is not CAN,
    or its bitrates differ from `bus` (the rig file's bus section: kind, nominal_bitrate_bps,
    data_bitrate_bps, as stewart-controller --print-plan gives it)."""
    link = read_link(name)
    if link.kind not in ("can", "vcan", "vxcan"):
        raise InterfaceError(
            f"{name} is not a CAN interface (link kind {link.kind}): name the CAN adapter's "
            "interface (can0, ...), `ip -details link show` tells them apart"
        )
    if not link.up:
        raise InterfaceError(
            f"{name} is down: `ip link set {name} up` (a CAN controller after setting its "
            f"bitrate: ip link set {name} type can bitrate "
            f"{(bus or {}).get('nominal_bitrate_bps', 1000000)} restart-ms 100)"
        )
    if link.kind != "can" or not bus:
        return link
    want = int(bus["nominal_bitrate_bps"])
    if link.bitrate_bps != want:
        raise InterfaceError(
            f"{name} runs at {link.bitrate_bps or 'no'} bit/s, the rig file's "
            f"bus.nominal_bitrate_bps is {want}: set one to the other (ip link set {name} down; "
            f"ip link set {name} type can bitrate {want}; ip link set {name} up)"
        )
    if bus.get("kind") == "fd":
        dwant = int(bus.get("data_bitrate_bps") or 0)
        if not link.fd or link.data_bitrate_bps != dwant:
            raise InterfaceError(
                f"{name}: the rig file's bus is CAN FD with a data bitrate of {dwant} bit/s, "
                f"the interface has {'FD off' if not link.fd else link.data_bitrate_bps}: "
                f"ip link set {name} type can bitrate {want} dbitrate {dwant} fd on"
            )
    elif link.fd:
        raise InterfaceError(
            f'{name} has CAN FD on, the rig file\'s bus.kind is classic: set kind = "fd" '
            f"and data_bitrate_bps, or `ip link set {name} type can fd off`"
        )
    return link
