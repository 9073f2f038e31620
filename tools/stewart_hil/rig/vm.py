"""`stewart-hil vm -- CMD`: runs CMD in a QEMU guest with a stock Debian kernel that has vcan.

The guest (virtme-ng) sees the host's file system read-only, with the directories given as
`rwdirs` writable; tools/vm/hil-env.sh prepares vcan0 (CAN FD MTU) and loopback multicast for
LCM before CMD runs. Output is streamed; CMD's exit code is returned; a guest that never comes
up is reported as a boot failure. KVM is used when a short probe shows it works, TCG otherwise.
"""

from __future__ import annotations

import contextlib
import os
import selectors
import shlex
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from collections.abc import Iterator
from pathlib import Path

from stewart_hil import provenance
from stewart_hil.errors import HilError
from stewart_hil.paths import MPL_CONFIG_DIR, ROOT, warm_mpl_cache
from stewart_hil.rig import progress

KERNEL_DIR = ROOT / ".cache" / "vm-kernel"
HIL_ENV = ROOT / "tools" / "vm" / "hil-env.sh"
MARK_UP = "stewart-hil-env: up"
MARK_READY = "stewart-hil-env: ready"
KVM_PROBE_TIMEOUT_S = 25.0
# Per user, not per clone: the verdict holds for the host until it reboots (its boot id).
KVM_PROBE_CACHE = (
    Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache") / "stewart-hil" / "kvm-probe"
)


class VmError(HilError):
    """The guest could not be started (missing kernel or virtme-ng) or did not boot."""


def kernel_image() -> Path:
    """The cached guest kernel; raises VmError naming the setup step that provides it."""
    images = sorted((KERNEL_DIR / "boot").glob("vmlinuz-*"))
    if not images or not (KERNEL_DIR / "READY").is_file():
        raise VmError(
            f"no guest kernel in {KERNEL_DIR} (./hil setup fetches Debian's linux-image-amd64 "
            "there when the host kernel has no vcan)"
        )
    return images[-1]


def _vng() -> str:
    venv_bin = Path(sys.executable).parent
    for cand in (venv_bin / "vng", shutil.which("vng")):
        if cand and Path(cand).is_file():
            return str(cand)
    raise VmError("vng (virtme-ng) not found: ./hil setup installs it into .venv")


def _env() -> dict[str, str]:
    env = dict(os.environ)
    # virtme-ng calls virtme-run by name: the venv's bin/ must be on PATH.
    env["PATH"] = f"{Path(sys.executable).parent}{os.pathsep}{env.get('PATH', '')}"
    env["PYTHONDONTWRITEBYTECODE"] = "1"
    return env


# The guest's command goes in a script under the checkout, which the guest sees at the same
# path: virtme-ng would otherwise carry it on the kernel command line (2048 bytes on x86, shared
# with its own arguments), and a longer one is cut there and the guest hangs at boot.
GUEST_SCRIPTS = ROOT / ".cache" / "hil" / "guest-commands"
# A TCG boot to the HIL environment takes about 30 s; ten times that is a hung boot.
BOOT_TIMEOUT_S = 300.0


@contextlib.contextmanager
def _command(
    cmd: list[str],
    rwdirs: list[Path],
    kvm: bool,
    memory: str,
    cpus: int,
    forward_ports: tuple[int, ...] = (),
) -> Iterator[list[str]]:
    """vng's argv for running `cmd` in the guest; its script is removed afterwards.
    `forward_ports`: TCP ports of the host's 127.0.0.1 forwarded to the same ports in the guest
    (QEMU's user network, restrict=on: the guest reaches nothing through it)."""
    env = ["env", "STEWART_HIL_GUEST=1", f"MPLCONFIGDIR={MPL_CONFIG_DIR}"]
    if forward_ports:
        env.append("STEWART_HIL_GUEST_NET=1")
    checkout = provenance.commit()
    if checkout:
        env.append(f"{provenance.COMMIT_ENV}={checkout}")
    argv = [_vng(), "--run", str(kernel_image()), "--force-9p", "--memory", memory]
    argv += ["--cpus", str(cpus), "--cwd", str(Path.cwd())]
    if not kvm:
        argv.append("--disable-kvm")
    for d in rwdirs:
        d.mkdir(parents=True, exist_ok=True)
        argv += ["--rwdir", str(d)]
    if forward_ports:
        fwd = ",".join(f"hostfwd=tcp:127.0.0.1:{p}-:{p}" for p in forward_ports)
        # One argument with `=`: vng's parser would take a value starting with `-` as a flag.
        argv.append(
            f"--qemu-opts=-netdev user,id=fwd,restrict=on,{fwd} -device virtio-net-pci,netdev=fwd"
        )
    GUEST_SCRIPTS.mkdir(parents=True, exist_ok=True)
    fd, name = tempfile.mkstemp(prefix="cmd-", suffix=".sh", dir=GUEST_SCRIPTS)
    script = Path(name)
    try:
        with os.fdopen(fd, "w") as f:
            f.write("exec " + shlex.join([*env, "bash", str(HIL_ENV), *cmd]) + "\n")
        yield [*argv, "--exec", shlex.join(["bash", str(script)])]
    finally:
        script.unlink(missing_ok=True)


def _boot_id() -> str:
    try:
        return Path("/proc/sys/kernel/random/boot_id").read_text().strip()
    except OSError:
        return "unknown"


KVM_PROBE_PID = KVM_PROBE_CACHE.with_suffix(".pid")  # a probe running in the background


def _cached_verdict() -> bool | None:
    """The cached KVM verdict of this host boot, None if there is none."""
    try:
        cached_boot, _, verdict = KVM_PROBE_CACHE.read_text().partition(" ")
    except OSError:
        return None
    return verdict.strip() == "kvm-ok" if cached_boot == _boot_id() else None


def _probe_running() -> bool:
    """A background probe other than this process is running."""
    try:
        pid = int(KVM_PROBE_PID.read_text())
        if pid == os.getpid():
            return False
        os.kill(pid, 0)
        return True
    except (OSError, ValueError):
        return False


def probe_in_background() -> None:
    """Starts the KVM probe detached (./hil does, before it builds: the build hides the probe's
    up to 25 s); kvm_works() then waits for its verdict. Nothing if a verdict or a probe exists."""
    if not os.access("/dev/kvm", os.R_OK | os.W_OK) or _cached_verdict() is not None:
        return
    if _probe_running():
        return
    try:
        KVM_PROBE_PID.parent.mkdir(parents=True, exist_ok=True)
        proc = subprocess.Popen(
            [sys.executable, "-m", "stewart_hil.rig.vm", "probe"],
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
            start_new_session=True,
        )
        KVM_PROBE_PID.write_text(str(proc.pid))
    except OSError:
        pass  # kvm_works() probes in the foreground then


def kvm_works() -> bool:
    """Probes KVM once per host boot (cached): a guest must come up within a short timeout."""
    if not os.access("/dev/kvm", os.R_OK | os.W_OK):
        return False
    if _probe_running():
        print("stewart-hil vm: waiting for the KVM probe started before the build", flush=True)
        deadline = time.monotonic() + KVM_PROBE_TIMEOUT_S + 10.0
        while _probe_running() and time.monotonic() < deadline:
            time.sleep(0.5)
    boot = _boot_id()
    verdict = _cached_verdict()
    if verdict is not None:
        return verdict
    print(
        f"stewart-hil vm: probing KVM (once per host boot, up to {KVM_PROBE_TIMEOUT_S:.0f} s; "
        f"verdict cached in {KVM_PROBE_CACHE})",
        flush=True,
    )
    with _command(["true"], [], kvm=True, memory="512M", cpus=1) as argv:
        # Its own process group: on a timeout the hung QEMU under vng must go too (killing vng
        # alone left a guest spinning a host CPU for the rest of the run, slowing the HIL tier).
        proc = subprocess.Popen(
            argv,
            env=_env(),
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
            text=True,
            start_new_session=True,
        )
        try:
            out, _ = proc.communicate(timeout=KVM_PROBE_TIMEOUT_S)
            ok = proc.returncode == 0 and MARK_READY in out
        except subprocess.TimeoutExpired:
            ok = False
        finally:
            if proc.poll() is None:
                with contextlib.suppress(ProcessLookupError):
                    os.killpg(proc.pid, signal.SIGKILL)
                proc.wait()
    try:
        KVM_PROBE_CACHE.parent.mkdir(parents=True, exist_ok=True)
        KVM_PROBE_CACHE.write_text(f"{boot} {'kvm-ok' if ok else 'kvm-hangs'}\n")
    except OSError as e:  # a read-only home: probe again next time
        print(f"stewart-hil vm: notice: cannot cache the KVM verdict ({e})", flush=True)
    return ok


def run_in_vm(
    cmd: list[str],
    rwdirs: list[Path] | None = None,
    kvm: str = "auto",
    memory: str = "2G",
    cpus: int = 2,
    timeout_s: float = 3600.0,
    quiet: bool = False,
    forward_ports: tuple[int, ...] = (),
) -> int:
    """Runs `cmd` in the guest and returns its exit code; raises VmError on a boot failure.
    `forward_ports`: host 127.0.0.1 TCP ports forwarded into the guest (_command)."""
    use_kvm = kvm == "on" or (kvm == "auto" and kvm_works())
    warm_mpl_cache()  # the guest's processes share it (paths.MPL_CONFIG_DIR)
    dirs = [*(rwdirs or []), MPL_CONFIG_DIR]
    with _command(cmd, dirs, use_kvm, memory, cpus, forward_ports) as argv:
        if not quiet:
            print(
                f"stewart-hil vm: booting {kernel_image().name} ({'KVM' if use_kvm else 'TCG'})",
                flush=True,
            )
        start = time.monotonic()
        proc = subprocess.Popen(
            argv, env=_env(), stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, bufsize=1
        )
        assert proc.stdout is not None
        seen_up = seen_ready = False
        tail: list[str] = []
        sel = selectors.DefaultSelector()
        sel.register(proc.stdout, selectors.EVENT_READ)
        try:
            while True:
                if time.monotonic() - start > timeout_s:
                    proc.kill()
                    raise VmError(f"the guest did not finish within {timeout_s:.0f} s: killed")
                if not seen_up and time.monotonic() - start > BOOT_TIMEOUT_S:
                    proc.kill()
                    raise VmError(
                        f"the guest did not come up within {BOOT_TIMEOUT_S:.0f} s (it takes "
                        "about 30 s under TCG): killed; last output:\n" + "\n".join(tail)
                    )
                if not sel.select(timeout=1.0):
                    if proc.poll() is not None:
                        break
                    continue
                line = proc.stdout.readline()
                if not line:
                    break
                seen_up = seen_up or "stewart-hil-env:" in line
                tail = (tail + [line.rstrip()])[-20:]
                if line.startswith(progress.PREFIX):
                    progress.show(line[len(progress.PREFIX) :].rstrip())
                    continue
                progress.end()
                sys.stdout.write(line)
                if MARK_READY in line and not seen_ready and not quiet:
                    sys.stdout.write(
                        f"stewart-hil vm: guest ready after {time.monotonic() - start:.0f} s\n"
                    )
                seen_ready = seen_ready or MARK_READY in line
                sys.stdout.flush()
        finally:
            rc = proc.wait()
        if not seen_up:
            raise VmError(
                f"the guest did not boot (vng exit {rc}); last output:\n" + "\n".join(tail)
            )
        if not seen_ready:
            print("stewart-hil vm: the guest booted but its HIL environment failed", flush=True)
        return rc


if __name__ == "__main__":
    # `python -m stewart_hil.rig.vm probe`: the background probe of probe_in_background().
    if sys.argv[1:] == ["probe"]:
        try:
            kvm_works()
        finally:
            with contextlib.suppress(OSError):
                KVM_PROBE_PID.unlink()
