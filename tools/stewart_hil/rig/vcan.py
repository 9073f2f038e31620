"""`stewart-hil vcan up|down [--fd] [--can IFACE]`: native vcan interfaces, and the probe of whether
this kernel has them (if not, the HIL tier runs in the guest of `stewart-hil vm`)."""

from __future__ import annotations

import os
import socket
import subprocess
from pathlib import Path

from stewart_hil.errors import HilError


class VcanError(HilError):
    """A vcan interface could not be created or removed; the message says why."""


def kernel_has_can() -> bool:
    """True if this kernel has CAN sockets and the vcan driver (loaded or loadable)."""
    try:
        socket.socket(socket.AF_CAN, socket.SOCK_RAW, socket.CAN_RAW).close()
    except OSError:
        return False
    if Path("/sys/module/vcan").exists():
        return True
    return subprocess.run(["modprobe", "-q", "vcan"], check=False).returncode == 0


def _ip(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(["ip", *args], capture_output=True, text=True, check=False)


def vcan_up(iface: str = "vcan0", fd: bool = False) -> str:
    """Creates (if needed) and brings up `iface`; MTU 72 for CAN FD, 16 for classic CAN."""
    subprocess.run(["modprobe", "-q", "vcan"], check=False)
    if not Path(f"/sys/class/net/{iface}").exists():
        r = _ip("link", "add", "dev", iface, "type", "vcan")
        if r.returncode != 0:
            err = r.stderr.strip()
            if "Unknown device type" in err or "not supported" in err.lower():
                raise VcanError(
                    f"cannot create {iface}: this kernel has no vcan driver (CONFIG_CAN_VCAN; "
                    f"ip said: {err}). Run the HIL tests in the guest: stewart-hil vm -- CMD"
                )
            if "Operation not permitted" in err or os.geteuid() != 0:
                raise VcanError(
                    f"cannot create {iface}: needs root or CAP_NET_ADMIN (ip said: {err})"
                )
            raise VcanError(f"cannot create {iface}: ip said: {err}")
    for args in (("link", "set", iface, "mtu", "72" if fd else "16"), ("link", "set", iface, "up")):
        r = _ip(*args)
        if r.returncode != 0:
            raise VcanError(f"ip {' '.join(args)} failed: {r.stderr.strip()}")
    return f"{iface} up ({'CAN FD, mtu 72' if fd else 'classic CAN, mtu 16'})"


def vcan_down(iface: str = "vcan0") -> str:
    """Removes `iface`; removing an interface that does not exist is not an error."""
    if not Path(f"/sys/class/net/{iface}").exists():
        return f"{iface} does not exist"
    r = _ip("link", "del", "dev", iface)
    if r.returncode != 0:
        raise VcanError(f"cannot remove {iface}: ip said: {r.stderr.strip()}")
    return f"{iface} removed"
