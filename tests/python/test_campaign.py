"""`stewart-hil campaign` (tools/stewart_hil/experiments/campaign): schedules are the same for
the same seed and run wherever they are drawn; each invariant of the oracle flags what breaks
it; a violated run is written out, replayed bit for bit and shrunk; the two bugs campaigns found
and that are fixed stay fixed; 200 runs (the CI's share) meet every invariant but the recorded
open finding; 1 000 runs on a Dask LocalCluster of two workers give the local runs' bytes.
docs/reliability.md "Fault campaigns" has the figures."""

from __future__ import annotations

import copy
import csv
import json
import os
from pathlib import Path

import pytest
from stewart_hil.experiments import campaign
from stewart_hil.experiments.campaign import oracle, replay
from stewart_hil.experiments.campaign.schedule import (
    FAMILIES,
    Fault,
    draw_schedule,
    from_dict,
    rules_toml,
    to_dict,
)
from stewart_hil.experiments.campaign.sil_run import plan, run_schedule

# The CI's campaign: 200 runs of seed 1 with 3 faults a run. Every run meets every invariant
# but these, open findings of the campaign (docs/reliability.md "Fault campaigns"): run 168, a
# position jump of one cycle followed by a missing TPDO1 of another node stops with 1.5 mm
# against X = 1.38 mm. The test fails on a new violation and on this one's end (then remove it
# here).
CI_SEED, CI_RUNS, CI_OPEN = 1, 200, {168: {"excursion"}}
DASK_RUNS = 1000
# The sanitizer build's stewart-sil runs a campaign 14x slower (3.9 against 54 runs/s on two
# workers, `stewart-hil campaign --runs 100` with STEWART_HIL_BIN at each build's bin/): its tier
# runs a tenth of each campaign, which still puts every family through the sanitizers.
if os.environ.get("STEWART_HIL_PRESET") == "asan":
    CI_RUNS, DASK_RUNS = CI_RUNS // 10, DASK_RUNS // 10
    CI_OPEN = {run: kinds for run, kinds in CI_OPEN.items() if run < CI_RUNS}


def test_a_schedule_is_the_same_for_the_same_seed_and_run_and_differs_for_another():
    a, b = draw_schedule(7, 42, 3), draw_schedule(7, 42, 3)
    assert a == b and rules_toml(a) == rules_toml(b)
    assert draw_schedule(7, 43, 3) != a and draw_schedule(8, 42, 3) != a
    assert [from_dict(to_dict(f)) for f in a] == a
    # Every family is drawn: 13 families, 3000 draws.
    drawn = {f.family for run in range(1000) for f in draw_schedule(1, run, 3)}
    assert drawn == set(FAMILIES)


def test_an_unknown_family_is_refused_by_name():
    with pytest.raises(ValueError, match="fault family 'tpdo_melt'"):
        from_dict({"family": "tpdo_melt", "node": 1, "from_sync": 60, "until_sync": 61})


def _obs(states: dict[int, str], summary: dict) -> oracle.Observed:
    return oracle.Observed(summary, states, {n: [0.0] * 400 for n in range(1, 7)})


def _summary(reactions=(), resets=(), links=None, rules=None) -> dict:
    frames = {"sent": 10, "received": 10, "queue_drops": 0}
    base = {
        "controller": dict(frames),
        "bridge_controller_side": dict(frames),
        "plant": dict(frames),
        "bridge_plant_side": dict(frames),
        "bridge_received": {"to_plant": 10, "to_controller": 10},
        "bridge_forwarded": {"to_plant": 10, "to_controller": 10},
        "bridge_send_failures": 0,
        "bridge_pending": {"to_plant": 0, "to_controller": 0},
    }
    return {
        "reactions": list(reactions),
        "resets": list(resets),
        "links": {**base, **(links or {})},
        "faults": {"rules": rules or []},
    }


def test_each_invariant_flags_what_breaks_it():
    drop = [Fault("tpdo_drop", 2, 60, 60 + oracle.N_MISSING)]
    rule = [{"action": "drop", "applied": 0}]
    running = {c: "running" for c in range(0, 200)}
    # Explained: missing TPDO latched at the N-th missing cycle; not explained one later.
    latch = 60 + oracle.N_MISSING - 1
    ok = _summary([{"cycle": latch, "cause": "missing TPDO", "move_m": 1e-4}], rules=rule)
    states = {**running, **{c: "reacting" for c in range(latch, 200)}}
    assert oracle.check(drop, _obs(states, ok), 190) == []
    late = copy.deepcopy(ok)
    late["reactions"][0]["cycle"] = latch + 1
    assert any(v.startswith("unexplained") for v in oracle.check(drop, _obs(states, late), 190))
    none = _summary([{"cycle": 100, "cause": "EMCY", "move_m": 0.0}])
    assert any(v.startswith("unexplained") for v in oracle.check([], _obs(states, none), 190))
    # Detected: the same drop with the rig running on past its deadline.
    undetected = oracle.check(drop, _obs(running, _summary(rules=rule)), 190)
    assert any(v.startswith("undetected") for v in undetected), undetected
    # Bounded: more than X after the reaction.
    far = copy.deepcopy(ok)
    far["reactions"][0]["move_m"] = (oracle.X_UM + 1) * 1e-6
    assert any(v.startswith("excursion") for v in oracle.check(drop, _obs(states, far), 190))
    # Conserved: a frame the plant sent that the bridge never received, one lost to a queue.
    lost = _summary(links={"plant": {"sent": 11, "received": 10, "queue_drops": 0}}, rules=rule)
    assert any(v.startswith("lost") for v in oracle.check(drop, _obs(running, lost), 190))
    full = _summary(
        links={"controller": {"sent": 10, "received": 10, "queue_drops": 1}}, rules=rule
    )
    assert any(v.startswith("lost") for v in oracle.check(drop, _obs(running, full), 190))
    # The rules' own drops are not losses: 10 received, 2 dropped, 8 forwarded and received.
    dropped = _summary(
        links={
            "bridge_forwarded": {"to_plant": 10, "to_controller": 8},
            "controller": {"sent": 10, "received": 8, "queue_drops": 0},
        },
        rules=[{"action": "drop", "applied": 2}],
    )
    assert not [v for v in oracle.check(drop, _obs(running, dropped), 190) if "lost" in v]
    # Reset: accepted while the TPDO is missing; refused after everything cleared.
    accepted = copy.deepcopy(ok)
    accepted["resets"] = [{"cycle": latch, "accepted": True, "message": ""}]
    assert any(
        v.startswith("reset: accepted") for v in oracle.check(drop, _obs(states, accepted), 190)
    )
    refused = copy.deepcopy(ok)
    refused["resets"] = [{"cycle": 190, "accepted": False, "message": "no"}]
    assert any(
        v.startswith("reset: refused") for v in oracle.check(drop, _obs(states, refused), 190)
    )


def test_overlapping_bus_offs_are_off_from_the_first_to_the_next_restart():
    faults = [Fault("bus_off", 1, 155, 156), Fault("bus_off", 2, 155, 159)]
    assert oracle.bus_off_intervals(faults) == [(155, 156)]
    assert oracle.bus_off_intervals([Fault("bus_off", 1, 70, 75), Fault("bus_off", 1, 80, 81)]) == [
        (70, 75),
        (80, 81),
    ]


def test_a_violated_run_is_written_replayed_bit_for_bit_and_shrunk(tmp_path):
    # The open finding of the CI's campaign (CI_OPEN), as its run drew it.
    faults = draw_schedule(CI_SEED, 168, 3)
    o = run_schedule(faults)
    assert o.violations, "the recorded open finding no longer violates: update CI_OPEN"
    path = replay.write(tmp_path / "run.toml", o, CI_SEED, 168, 3, None)
    meta, again = replay.replay(path)
    assert meta["digest"] == o.digest == again.digest
    assert again.violations == o.violations
    small, tries = replay.shrink(o)
    assert len(small.faults) < len(faults) and small.violations and tries < 200
    shrunk = replay.write(tmp_path / "small.toml", small, CI_SEED, 168, 3, len(faults))
    assert campaign.run_replay(shrunk) == 0
    # An edited rule is refused (the header is the record), and so is a file without a record.
    edited = tmp_path / "edited.toml"
    edited.write_text(shrunk.read_text().replace("\nfrom_sync = ", "\nfrom_sync = 1", 1))
    with pytest.raises(replay.ReplayError, match="its rules are not the ones"):
        replay.read(edited)
    bare = tmp_path / "bare.toml"
    bare.write_text("seed = 1\n")
    with pytest.raises(replay.ReplayError, match="no campaign record"):
        replay.read(bare)
    with pytest.raises(replay.ReplayError, match="cannot read it"):
        replay.read(tmp_path / "none.toml")


def _resets(o):
    return [(r["cycle"], r["accepted"], r["message"]) for r in o.obs.summary["resets"]]


def test_a_reset_while_a_count_still_jumps_is_refused():
    # Found by a campaign (seed 1, run 44, shrunk to this fault): node 5's position 6.6 mm off
    # for 15 cycles. The reset in the middle of it was accepted (at rest no check judges a
    # count), the law held the pose the jump gave, and when the count came back the stop moved
    # the platform 27 mm. Now that reset is refused and the one after the fault is accepted.
    f = [Fault("tpdo_corrupt", 5, 72, 87, {"xor": 1})]
    o = run_schedule(f)
    assert o.violations == [], o.violations
    (c1, ok1, why1), (c2, ok2, _) = _resets(o)
    assert c1 == plan(f).reset_cycles[0] and not ok1 and "leg 5 measures" in why1, why1
    assert ok2 and "running" in [o.obs.states[c] for c in o.obs.states if c > c2]


def test_a_reset_while_a_drive_still_reports_operation_enabled_is_refused():
    # Found by a campaign (seed 1, run 331): node 5's TPDO1 held stale for 12 cycles on the
    # circle. The reset after the reaction was accepted while the stale frame still said
    # "operation enabled", the enable sequence skipped drive 5, and its true state (switch on
    # disabled) made the rig react again. Now that reset is refused.
    f = [Fault("tpdo_hold", 5, 65, 77)]
    o = run_schedule(f)
    assert o.violations == [], o.violations
    (_, ok1, why1), (_, ok2, _) = _resets(o)
    assert not ok1 and "drive 5 still reports operation enabled" in why1, why1
    assert ok2


def _table(out):
    with (out / "runs.csv").open() as fh:
        return list(csv.DictReader(fh))


def test_the_ci_campaign_meets_every_invariant_but_its_open_finding(tmp_path):
    rc = campaign.run_campaign(CI_RUNS, CI_SEED, 3, 2, None, tmp_path, shrink_max=0)
    rows = _table(tmp_path)
    assert [int(r["run"]) for r in rows] == list(range(CI_RUNS))
    violated = {
        int(r["run"]): {v.split(":", 1)[0] for v in r["violations"].split(" | ")}
        for r in rows
        if r["violations"]
    }
    assert violated == CI_OPEN, violated
    assert rc == (1 if CI_OPEN else 0)
    t = json.loads((tmp_path / "summary.json").read_text())
    # What was judged: reactions of most kinds, detections due and met, resets both ways.
    # (seed 1's 200 runs: 183 reacted, 6 causes, 162 detections, 122 and 167 resets)
    assert t["runs_with_a_reaction"] > CI_RUNS // 2
    assert len(t["reactions_by_cause"]) >= 4, t["reactions_by_cause"]
    for key in ("detected_in_time", "resets_while_a_fault_was_present"):
        assert t[key] > CI_RUNS // 4, (key, t[key])
    assert t["resets_after_every_fault_cleared"] > CI_RUNS // 4
    assert len(list((tmp_path / "violations").glob("run-*.toml"))) == len(CI_OPEN)


def test_a_thousand_runs_on_a_dask_cluster_give_the_local_runs_bytes(tmp_path):
    from dask import distributed  # in tools/requirements.txt: missing, this test fails

    local_runs = CI_RUNS // 4  # the first runs, locally: the Dask runs must give their bytes
    campaign.run_campaign(local_runs, CI_SEED, 3, 2, None, tmp_path / "local", shrink_max=0)
    with distributed.LocalCluster(
        n_workers=2, threads_per_worker=1, processes=True, host="127.0.0.1", dashboard_address=None
    ) as cluster:
        campaign.run_campaign(
            DASK_RUNS, CI_SEED, 3, None, cluster.scheduler_address, tmp_path / "dask", shrink_max=0
        )
    local, dask = _table(tmp_path / "local"), _table(tmp_path / "dask")
    assert len(dask) == DASK_RUNS
    assert dask[:local_runs] == local
    assert json.loads((tmp_path / "dask" / "summary.json").read_text())["workers"] == 2


def test_a_run_stewart_sil_refuses_is_an_error_naming_it(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text('seed = 1\n[[rule]]\ndirection = "sideways"\naction = "drop"\ncob_id = 1\n')
    with pytest.raises(campaign.sil_run.CampaignRunError, match="stewart-sil exit 2 on .*bad.toml"):
        run_schedule([], rules_file=bad)


def test_an_unreachable_scheduler_and_bad_counts_are_refused(tmp_path):
    with pytest.raises(campaign.CampaignError, match="no Dask scheduler there"):
        campaign.run_campaign(1, 1, 1, None, "tcp://127.0.0.1:9", tmp_path)
    with pytest.raises(campaign.CampaignError, match="must be >= 1"):
        campaign.run_campaign(0, 1, 1, 1, None, tmp_path)


OPEN = sorted((Path(__file__).parent.parent / "campaign" / "open").glob("*.toml"))


@pytest.mark.parametrize("path", OPEN, ids=[p.stem for p in OPEN])
def test_the_open_findings_still_break_their_invariants(path: Path) -> None:
    # Shrunk runs of docs/reliability.md "Fault campaigns", "Open": each still breaks an invariant
    # it broke when it was found. When one stops, it is fixed: move it to a regression test.
    meta, o = replay.replay(path)
    recorded = {v.split(":", 1)[0] for v in meta["violations"]}
    now = {v.split(":", 1)[0] for v in o.violations}
    assert now & recorded, (path.name, o.violations)
