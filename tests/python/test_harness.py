"""The HIL harness itself, natively: the process runner always stops what it started, vcan setup
says clearly why it cannot work, and a guest that cannot boot is reported as a boot failure."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from hil_fixtures import ProcessRunner
from stewart_hil.rig import vcan, vm


def test_process_runner_stops_with_sigint_first(tmp_path):
    runner = ProcessRunner(tmp_path, stop_timeout_s=5.0)
    m = runner.start("sleeper", [sys.executable, "-c", "import time; time.sleep(60)"])
    time.sleep(0.2)
    runner.stop_all()
    assert m.proc.returncode == -signal.SIGINT or m.proc.returncode == 1  # KeyboardInterrupt
    assert "KeyboardInterrupt" in m.stderr()


def _grandchild_after_sigint(restore: bool) -> str:
    """A child started with SIGINT ignored (as a shell's background job starts it) starts a
    sleeper, sends it SIGINT and prints how the sleeper ended."""
    code = (
        "import signal, subprocess, sys, time\n"
        "from stewart_hil.paths import restore_stop_signals\n"
        f"{'restore_stop_signals()' if restore else 'pass'}\n"
        "p = subprocess.Popen([sys.executable, '-c', 'import time; time.sleep(30)'],"
        " stderr=subprocess.DEVNULL)\n"
        "time.sleep(1.0)\n"
        "p.send_signal(signal.SIGINT)\n"
        "try:\n    print(p.wait(timeout=5))\nexcept subprocess.TimeoutExpired:\n"
        "    p.kill(); print('ignored')\n"
    )
    r = subprocess.run(
        [sys.executable, "-c", code],
        capture_output=True,
        text=True,
        timeout=60,
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_IGN),
    )
    assert r.returncode == 0, r.stderr
    return r.stdout.strip()


def test_processes_started_from_a_background_job_still_stop_on_sigint():
    # Without the reset the sleeper inherits the ignored SIGINT (the failure the reset is for);
    # with it the sleeper ends on SIGINT (killed by it, or KeyboardInterrupt: exit 1), as it
    # would started from a terminal.
    assert _grandchild_after_sigint(restore=False) == "ignored"
    assert _grandchild_after_sigint(restore=True) in (str(-signal.SIGINT), "1")


def test_process_runner_kills_what_ignores_sigint(tmp_path):
    code = (
        "import signal, sys, time; signal.signal(signal.SIGINT, signal.SIG_IGN); "
        "print('ready', flush=True); time.sleep(60)"
    )
    runner = ProcessRunner(tmp_path, stop_timeout_s=0.5)
    m = runner.start("stubborn", [sys.executable, "-c", code])
    deadline = time.monotonic() + 10
    while "ready" not in m.stdout() and time.monotonic() < deadline:
        time.sleep(0.05)
    t0 = time.monotonic()
    runner.stop_all()
    assert m.proc.returncode == -signal.SIGKILL
    assert time.monotonic() - t0 < 5.0  # the 0.5 s timeout, then SIGKILL: no hang


def test_vcan_up_explains_a_kernel_without_can_or_works():
    if vcan.kernel_has_can():
        # A kernel with vcan: the interface really is created and removed (needs root).
        name = f"vct{os.getpid() % 10000}"
        assert "up" in vcan.vcan_up(name, fd=True)
        try:
            mtu = int(open(f"/sys/class/net/{name}/mtu").read())
            assert mtu == 72
        finally:
            assert "removed" in vcan.vcan_down(name)
    else:
        with pytest.raises(vcan.VcanError, match="no vcan driver.*stewart-hil vm"):
            vcan.vcan_up("vcan9")


def test_cli_vcan_error_is_one_clear_line():
    if vcan.kernel_has_can():
        pytest.fail("this check is for kernels without CAN; the branch above covers the other")
    r = subprocess.run(
        [sys.executable, "-m", "stewart_hil.cli", "vcan", "up", "--can", "vcan9"],
        capture_output=True,
        text=True,
        check=False,
    )
    assert r.returncode == 2
    assert r.stderr.startswith("stewart-hil: error: cannot create vcan9")
    assert "Traceback" not in r.stderr


def test_a_guest_that_cannot_boot_is_reported_as_such(tmp_path, monkeypatch):
    fake = tmp_path / "vm-kernel"
    (fake / "boot").mkdir(parents=True)
    (fake / "boot" / "vmlinuz-0.0.0-broken").write_bytes(b"not a kernel image")
    (fake / "READY").write_text("broken\n")
    monkeypatch.setattr(vm, "KERNEL_DIR", fake)
    with pytest.raises(vm.VmError, match="did not boot"):
        vm.run_in_vm(["true"], kvm="off", timeout_s=120, quiet=True)


def test_missing_guest_kernel_names_the_setup_step(tmp_path, monkeypatch):
    monkeypatch.setattr(vm, "KERNEL_DIR", tmp_path / "absent")
    with pytest.raises(vm.VmError, match=r"\./hil setup"):
        vm.kernel_image()


def test_the_guest_is_told_the_hosts_commit(monkeypatch):
    # The guest records the host's commit (its git over 9p costs seconds a call); a process
    # given one reports it without asking git. The command reaches the guest as a script (the
    # kernel command line is too short for a long one), removed once the guest is done.
    from stewart_hil import provenance

    monkeypatch.delenv(provenance.COMMIT_ENV, raising=False)
    host = provenance.commit()
    assert host, "this test runs in the project's checkout"
    monkeypatch.setattr(vm, "kernel_image", lambda: Path("vmlinuz-any"))  # none needed here
    with vm._command(["true"], [], kvm=False, memory="1G", cpus=1) as argv:
        script = Path(argv[-1].split()[-1])
        assert f"{provenance.COMMIT_ENV}={host}" in script.read_text()
    assert not script.exists()
    monkeypatch.setenv(provenance.COMMIT_ENV, "0123456789ab")
    assert provenance.commit() == "0123456789ab"
