"""`stewart-hil paper` regenerates every result from scratch: files, tables and the caveats."""

from __future__ import annotations

import subprocess
import sys
import time


def test_paper_regenerates_everything(tmp_path):
    # The goal (under a minute) is a figure of the release build, reported by the command
    # itself and in docs/control.md, never asserted: this test also runs under ASan.
    t0 = time.monotonic()
    r = subprocess.run(
        [sys.executable, "-m", "stewart_hil.cli", "paper", "--out", str(tmp_path)],
        capture_output=True,
        text=True,
        timeout=300,
    )
    elapsed = time.monotonic() - t0
    assert r.returncode == 0, r.stderr
    for name in (
        "summary.md",
        "pulse.png",
        "circle.png",
        "step.png",
        "pulse.csv",
        "pulse_gravity_off.csv",
        "circle_lqr.csv",
        "step_pd05.csv",
        "step_pd1.csv",
    ):
        assert (tmp_path / name).is_file() and (tmp_path / name).stat().st_size > 0, name
    summary = (tmp_path / "summary.md").read_text()
    assert "3 are unstable" in summary  # caveat (a): the open loop diverges
    assert "gravity off" in summary
    # LQR in (b) and (c), LQR + the disturbance observer in both, and both again in (d).
    assert summary.count("| LQR (") == 3 and summary.count("| PD printed") == 2
    assert summary.count("| LQR + disturbance observer") == 3
    assert "K_D = 35" in summary and "K_D = 70" in summary  # caveat (b): both PD gains
    print(f"stewart-hil paper took {elapsed:.1f} s in this build")
