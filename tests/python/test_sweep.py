"""`stewart-hil sweep` (tools/stewart_hil/sweep.py): a grid and a random sample of SIL runs give
one row per run with its parameters, the rows do not depend on where they ran (two local
processes, or a Dask distributed cluster of two workers on loopback), the plot and summaries are
written, and a parameter that is nothing the rig knows is refused by name."""

from __future__ import annotations

import csv
import json

import pytest
from stewart_hil.experiments import sweep

GRID = ["payload_kg=0,1", "disturbance_observer_omega_rad_s=0,40", "duration_s=1.5"]


def _rows(path):
    with path.open() as f:
        return list(csv.DictReader(f))


def test_a_grid_runs_every_combination_and_writes_rows_summaries_and_a_plot(tmp_path):
    rc = sweep.run_sweep(GRID, [], 0, 1, 2, None, tmp_path)
    assert rc == 0
    rows = _rows(tmp_path / "runs.csv")
    assert [(r["payload_kg"], r["disturbance_observer_omega_rad_s"]) for r in rows] == [
        ("0", "0"),
        ("0", "40"),
        ("1", "0"),
        ("1", "40"),
    ]
    assert all(r["state"] == "stopped" and r["reaction"] == "False" for r in rows)
    rms = {
        (r["payload_kg"], r["disturbance_observer_omega_rad_s"]): float(r["rms_error_m"])
        for r in rows
    }
    # The swept parameters act: an unknown 1 kg payload costs tracking without the disturbance
    # observer, which wins most of it back (docs/control.md "Disturbance observer").
    assert rms[("1", "0")] > 10 * rms[("0", "0")]
    assert rms[("1", "40")] < 0.5 * rms[("1", "0")]
    summaries = sorted((tmp_path / "runs").glob("*.json"))
    assert len(summaries) == 4
    assert json.loads(summaries[3].read_text())["params"]["payload_kg"] == "1"
    assert (tmp_path / "rms.png").stat().st_size > 1000


def test_a_random_sample_is_reproducible_from_its_seed():
    a = sweep.random_runs({"payload_kg": (-2.0, 2.0)}, 5, seed=7)
    assert a == sweep.random_runs({"payload_kg": (-2.0, 2.0)}, 5, seed=7)
    assert a != sweep.random_runs({"payload_kg": (-2.0, 2.0)}, 5, seed=8)
    assert all(-2.0 <= float(r["payload_kg"]) <= 2.0 for r in a)


def test_a_dask_cluster_gives_the_same_rows_as_local_processes(tmp_path):
    from dask import distributed  # in tools/requirements.txt: missing, this test fails

    sweep.run_sweep(GRID, [], 0, 1, 2, None, tmp_path / "local")
    with distributed.LocalCluster(
        n_workers=2,
        threads_per_worker=1,
        processes=True,
        host="127.0.0.1",
        dashboard_address=None,
    ) as cluster:
        rc = sweep.run_sweep(GRID, [], 0, 1, None, cluster.scheduler_address, tmp_path / "dask")
    assert rc == 0
    assert _rows(tmp_path / "dask" / "runs.csv") == _rows(tmp_path / "local" / "runs.csv")


def test_an_unknown_parameter_or_an_unreachable_scheduler_is_refused(tmp_path):
    with pytest.raises(sweep.SweepError, match="'rate_Hz': not a key of config/rig.toml"):
        sweep.run_sweep(["rate_Hz=250,500"], [], 0, 1, 1, None, tmp_path)
    with pytest.raises(sweep.SweepError, match="NAME=V1,V2"):
        sweep.run_sweep(["payload_kg"], [], 0, 1, 1, None, tmp_path)
    with pytest.raises(sweep.SweepError, match="no Dask scheduler"):
        sweep.run_sweep(["payload_kg=0"], [], 0, 1, 1, "tcp://127.0.0.1:9", tmp_path)
