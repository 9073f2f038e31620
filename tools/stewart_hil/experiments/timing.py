"""`stewart-hil timing`: the rig's timing measured against cyclictest in the same environment.

For each rate (and with/without CPU load, classic or FD bus), three rig sessions (lcm-logger,
stewart-can2lcm and a fresh realtime stewart-plant on one CPU each time): the baseline's first
half, stewart-controller holding the platform with the wall clock at SCHED_FIFO on its CPU, the
baseline's second half. In each half the same controller and rig file, one priority below,
hold the platform as the traffic source (the plant answers, bridge and logger record) while
cyclictest measures on the controller's CPU at its interval and priority: the run's environment
minus the controller's own timing. The halves are pooled. Each point gives the controller's
wake-up latency next to cyclictest's, SYNC jitter from the bridge's kernel timestamps, TPDO
arrival after SYNC, compute per tick, missed and late cycles, the longest run of them, bus load
(the calculator's worst case and the observed), drops, and per phase the frame rate and the
processes' CPU time. `evaluate()` holds the checks the timing tests assert (docs/timing.md says
where each bound comes from).
"""

from __future__ import annotations

import json
import math
import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from stewart_hil.rig.processes import RigError

PRIORITY = 80  # the controller's SCHED_FIFO priority (config controller.fifo_priority)
STALL_PRIORITY = 90  # the negative control's, above the controller's
# The latency ratio bound: the controller's p99 wake-up latency over cyclictest's p99, same
# run, same CPU, interval and priority (the baseline with the rig's traffic). A p99 of 1000
# heavy-tailed samples moves a lot between runs. 13 healthy runs of the CI's point in the TCG
# guest measured 0.45-2.45 (log mean -0.049, log sd 0.469); the one-sided 1-in-200 prediction
# bound of a log-normal fit, exp(m + t(0.995, 12) s sqrt(1 + 1/13)) (prediction_bound), is 4.21,
# so 4.3. The stalled negative control measured 8.6-11.8 on a quiet host (docs/timing.md "False
# alarms"), and the late wake-up check separates it by far more. The goal of 1.1 is for a
# real-time machine.
K_P99 = 4.3
# The p99 ratio bound on a native PREEMPT_RT machine (Profile PREEMPT_RT): what the p99's own
# sampling error allows at the test's sample counts (p99_ratio_bound_from_sampling: 1.08 at
# 500 Hz and 1.06 at 1 kHz over 20 s), rounded up; the goal docs/timing.md names. The guest's
# K_P99 is 4.3 because its freezes make the ratio spread five times what sampling alone gives;
# repeated runs on the RT machine (`stewart-hil timing-stats`) measure its own spread, as the
# guest's did.
K_P99_RT = 1.1
# The periodic check's bound [robust standard errors] (periodic_excess). Over 10 healthy runs of
# the CI's point in the guest the statistic was 2.6-8.9 (mean 4.92, sd 2.08; its largest at a
# period of 5 cycles, the heartbeats' 100 ms); their one-sided 1-in-200 prediction bound,
# mean + t(0.995, 9) sd sqrt(1 + 1/10) (prediction_bound), is 12.0. The shim's 1 ms sleep every
# 10th tick gave 24-62 in 10 of 10 runs (docs/timing-power.md "What the checks catch").
K_PERIODIC = 12.0
# The CPU check's bound: the measured controller's CPU time over the traffic source's
# (cpu_ratio). From 55 runs of the CI's point that add no CPU: the 10 healthy ones, the 30 of the
# regressions that only wait (SCHED_OTHER, the sleep, the mutex), 10 under host load (5 healthy,
# 5 with the sleep), 4 later healthy ones and a fresh-clone CI's 1.324, which failed the first
# bound (1.29, from the 10 healthy alone: 0.955-1.139, log sd 0.062): 0.840-1.324, log mean
# 0.038, sd 0.101; the 1-in-200 prediction bound of a log-normal fit is 1.363, so 1.37. The
# shim's +50 % cycle compute gave 1.08-1.66 on a quiet host (caught in 5 of 10; 7 at 1.29) and
# 1.39-1.67 under load (5 of 5).
K_CPU = 1.37
# Other frames (SDO, NMT, EMCY) at the worst case of an 8-byte classic frame [bit times]:
# 8 n + 47 + floor((33 + 8 n) / 4) for n = 8 (can_protocol/spec.md, bus-load section).
OTHER_FRAME_BITS = 135


@dataclass
class Point:
    """One measured point (figures in us unless named otherwise)."""

    env: str
    rate_hz: float
    load: bool
    fd: bool
    stalled: bool = False
    repeat: int = 0
    refused: str = ""  # why the point did not run (e.g. the bus budget)
    cycles: int = 0
    cyc_p50_us: float = 0.0
    cyc_p99_us: float = 0.0
    cyc_p999_us: float = 0.0
    cyc_late_fraction: float = 0.0  # cyclictest wake-ups later than T/2
    ctl_p50_us: float = 0.0
    ctl_p99_us: float = 0.0
    ctl_p999_us: float = 0.0
    ctl_wake_late_fraction: float = 0.0  # controller wake-ups later than T/2
    late_cycle_fraction: float = 0.0  # the controller's: woke > T/2 late or a TPDO missed
    # The controller's own timing misses: cycles woken > T/2 late plus skipped periods, over
    # all grid periods (what cyclictest's fraction > T/2 is the baseline of).
    missed_fraction: float = 0.0
    miss_factor: float = 1.0  # variance factor of the misses' correlation (miss_factor())
    wake_miss_factor: float = 1.0  # the same for the late wake-ups alone (the asserted check)
    grid_periods: int = 0  # executed cycles plus the periods skipped between them
    longest_late_run: int = 0
    overruns: int = 0
    period_mean_ms: float = 0.0  # Welford, from the controller
    period_std_us: float = 0.0
    exec_mean_us: float = 0.0
    exec_std_us: float = 0.0
    compute_p50_us: float = 0.0
    compute_p99_us: float = 0.0
    tpdo_p50_us: float = 0.0
    tpdo_p99_us: float = 0.0
    sync_jitter_std_us: float = 0.0
    sync_jitter_p01_us: float = 0.0
    sync_jitter_p99_us: float = 0.0
    sync_closer_than_half: int = 0
    bus_load_worst_percent: float = 0.0
    bus_load_observed_percent: float = 0.0
    kernel_drops: int = 0  # controller + plant + bridge
    bridge_own_drops: int = 0
    frames_missing_from_log: int = 0
    reaction: str = ""
    out: str = ""
    baseline: str = "traffic"  # cyclictest's environment: "traffic" or "idle" (run_point)
    # The largest excess of one phase of a period of cycles over the run's median wake-up
    # latency (periodic_excess): in robust standard errors, its period and phase, and in us.
    periodic_z: float = 0.0
    periodic_period: int = 0
    periodic_phase: int = 0
    periodic_excess_us: float = 0.0
    # The profile whose bounds evaluate() applies (PROFILES; "" for the guest's).
    profile: str = ""
    # The test-only regression preloaded into the measured controller (tests/timing), or "".
    inject: str = ""
    # The measured controller's threads as the kernel schedules them while it holds the
    # platform (/proc/PID/task/TID/stat: policy and rt_priority), e.g. ["FIFO 80", "FIFO 80"].
    ctl_sched: list[str] = field(default_factory=list)
    # Per phase (before, run, after): frames on the bus per second and each process's CPU
    # time over the phase's window [% of one CPU] (docs/timing.md, "The baseline").
    frames_per_s: dict[str, float] = field(default_factory=dict)
    cpu_percent: dict[str, dict[str, float]] = field(default_factory=dict)
    wake_us: list[float] = field(default_factory=list, repr=False)
    jitter_us: list[float] = field(default_factory=list, repr=False)

    @property
    def period_us(self) -> float:
        return 1e6 / self.rate_hz

    @property
    def name(self) -> str:
        return (
            f"{self.rate_hz:g}Hz{'-load' if self.load else ''}{'-fd' if self.fd else ''}"
            f"{'-stalled' if self.stalled else ''}{'-idle' if self.baseline == 'idle' else ''}"
            f"{f'-{self.inject}' if self.inject else ''}{f'-r{self.repeat}' if self.repeat else ''}"
        )


@dataclass(frozen=True)
class Profile:
    """What the timing tests measure and assert where they run (docs/timing.md "Where the
    checks run"): the points of the CI's timing test, the p99 ratio bound, and whether skipped
    periods are held to the baseline too."""

    name: str
    points: tuple[tuple[float, bool], ...]  # (rate [Hz], CAN FD) of the timing test
    k_p99: float
    assert_skips: bool  # the missed fraction including skipped periods, against cyclictest's


# The TCG guest (this project's CI): 50 Hz, the rate whose false alarms were measured there.
GUEST = Profile("TCG guest", ((50.0, False),), K_P99, assert_skips=False)
# A native kernel without PREEMPT_RT (a hosted GitHub runner: vcan in a network namespace): the
# guest's point and bounds, which were measured only in the guest.
NATIVE = Profile("native", ((50.0, False),), K_P99, assert_skips=False)
# A native PREEMPT_RT kernel: 500 Hz on the classic bus and 1 kHz on CAN FD (the classic bus's
# worst case at 1 kHz is 133 % of it); no guest freezes and a tick of microseconds, so a skipped
# period is the controller's own miss and is held to cyclictest's late fraction as well.
PREEMPT_RT = Profile("native PREEMPT_RT", ((500.0, False), (1000.0, True)), K_P99_RT, True)
PROFILES = {p.name: p for p in (GUEST, NATIVE, PREEMPT_RT)}


def p99_ratio_bound_from_sampling(n: int, runs: int = 200) -> float:
    """The ratio of two p99s, each of n independent samples of the same exponential-tailed
    latency, that one healthy run in `runs` exceeds: a quantile's asymptotic variance
    p (1 - p) / (n f(q)^2) makes a p99's relative standard error sqrt(p / ((1 - p) n)) /
    ln(1 / (1 - p)); the log ratio of two has sqrt(2) times that; its one-sided normal bound."""
    from statistics import NormalDist

    p = 0.99
    rel = math.sqrt(p / ((1.0 - p) * n)) / math.log(1.0 / (1.0 - p))
    return math.exp(NormalDist().inv_cdf(1.0 - 1.0 / runs) * math.sqrt(2.0) * rel)


def preempt_rt() -> bool:
    """True on a PREEMPT_RT kernel (/sys/kernel/realtime is 1; older ones say it in uname -v)."""
    try:
        return Path("/sys/kernel/realtime").read_text().strip() == "1"
    except OSError:
        return "PREEMPT_RT" in os.uname().version


def current_profile() -> Profile:
    """The profile of where this runs: the test guest, a native PREEMPT_RT kernel, or another
    native kernel."""
    from stewart_hil.rig.guest import in_guest

    if in_guest():
        return GUEST
    return PREEMPT_RT if preempt_rt() else NATIVE


@dataclass
class Verdict:
    check: str
    ok: bool
    detail: str


def late_margin(p_ctl: float, p_base: float, n: int, factor: float = 1.0) -> float:
    """How much larger than the baseline's late fraction the controller's may be, from a
    two-sample test of "both fractions are equal": one period (1/n, the fraction's quantum)
    plus three standard deviations of the difference of two fractions of n grid periods each,
    sqrt(2 p (1 - p) f / n), with p the pooled fraction (p_ctl + p_base) / 2, at least one
    sample's worth (1/n), and f the variance factor of correlated misses (`miss_factor`): the
    guest's freezes of 20-40 ms cost a few consecutive periods at once. 3 sigma: a controller
    as good as the baseline fails with a probability of about 0.1 %."""
    p = max((p_ctl + p_base) / 2.0, 1.0 / n)
    return 1.0 / n + 3.0 * math.sqrt(2.0 * p * (1.0 - p) * max(factor, 1.0) / n)


def miss_factor(missed: np.ndarray) -> float:
    """Variance factor of a fraction of a 0/1 sequence modelled as a two-state Markov chain:
    (1 + l) / (1 - l), l = 1 - 1/L - 1/M the lag-one correlation, L and M the mean lengths of
    the runs of misses and of the runs between them. Isolated misses give 1, runs of L misses
    far apart give 2 L - 1; anti-correlated or saturated sequences give 1 (never below)."""
    runs: dict[bool, list[int]] = {True: [], False: []}
    prev, length = None, 0
    for x in missed.astype(bool):
        if x == prev:
            length += 1
        else:
            if prev is not None:
                runs[bool(prev)].append(length)
            prev, length = x, 1
    if prev is not None:
        runs[bool(prev)].append(length)
    if not runs[True] or not runs[False]:
        return 1.0
    lag = 1.0 - 1.0 / float(np.mean(runs[True])) - 1.0 / float(np.mean(runs[False]))
    lag = min(max(lag, 0.0), 0.999)
    return (1.0 + lag) / (1.0 - lag)


# The periods the periodic check looks at [cycles]: up to 25, so that each phase has at least 40
# of the CI point's 1000 cycles (a median of 40 is within 0.2 robust sigma of normal).
PERIODIC_MAX_PERIOD = 25


def periodic_excess(wake_us: np.ndarray, max_period: int = PERIODIC_MAX_PERIOD) -> tuple:
    """The phase of a period of cycles whose wake-ups are latest against the rest: for each
    period P in 2..max_period and phase j, the median latency of cycles j, j + P, j + 2P, ...
    minus the run's median, in standard errors of a median of that many draws (1.2533 sigma /
    sqrt(m), sigma the run's MAD x 1.4826). A loop that does something extra every N ticks (a
    sleep, a flush, a lock) shows as one phase of N far above the rest, where the guest's random
    latencies spread over all phases alike. Returns (z, P, j, excess [us]) of the largest z."""
    x = np.asarray(wake_us, dtype=float)
    if x.size < 4 * max_period:
        return 0.0, 0, 0, 0.0
    med = float(np.median(x))
    sigma = 1.4826 * float(np.median(np.abs(x - med)))
    if sigma <= 0:
        return 0.0, 0, 0, 0.0
    best = (0.0, 0, 0, 0.0)
    for period in range(2, max_period + 1):
        for phase in range(period):
            part = x[phase::period]
            excess = float(np.median(part)) - med
            z = excess / (1.2533 * sigma / math.sqrt(part.size))
            if z > best[0]:
                best = (z, period, phase, excess)
    return best


def cpu_ratio(pt: Point) -> float:
    """The measured controller's CPU time per second of its run over the traffic source's in the
    baseline's halves: the same binary and rig file holding the same platform, one priority
    below (docs/timing.md "The baseline"); nan where a phase's figure is missing (an idle
    baseline has no traffic source)."""
    c = pt.cpu_percent
    try:
        base = (c["before"]["controller"] + c["after"]["controller"]) / 2.0
        return c["run"]["controller"] / base
    except (KeyError, TypeError, ZeroDivisionError):
        return float("nan")


def evaluate(pt: Point, k: float | None = None) -> list[Verdict]:
    """The timing tests' checks, each relative to the same run's baseline or to the period.
    The wake-up check compares like with like: the controller's cycles woken more than T/2
    late against cyclictest's wake-ups later than T/2 (both a timer wake-up at the same
    priority on the same CPU). The skipped periods are reported (missed_fraction), not
    asserted: they also count the cycle's own work (the TPDO wait, up to T/2 after SYNC, and
    the tick) pushed past the next deadline, which no wake-up baseline measures
    (docs/timing.md, "Why the skipped periods are not asserted")."""
    prof = PROFILES.get(pt.profile, GUEST)
    k = prof.k_p99 if k is None else k
    n = max(pt.cycles, 1)
    margin = late_margin(pt.ctl_wake_late_fraction, pt.cyc_late_fraction, n, pt.wake_miss_factor)
    sched = pt.ctl_sched[0] if pt.ctl_sched else "not recorded"
    verdicts = [
        Verdict(
            f"the controller's loop runs SCHED_FIFO {PRIORITY} as the kernel has it",
            sched == f"FIFO {PRIORITY}",
            f"main thread {sched}",
        ),
        Verdict(
            "p99 wake-up latency <= k x cyclictest p99",
            pt.ctl_p99_us <= k * pt.cyc_p99_us,
            f"{pt.ctl_p99_us:.0f} us vs {k:g} x {pt.cyc_p99_us:.0f} us",
        ),
        Verdict(
            "late wake-up fraction <= cyclictest's late fraction + margin",
            pt.ctl_wake_late_fraction <= pt.cyc_late_fraction + margin,
            f"{pt.ctl_wake_late_fraction:.4f} vs {pt.cyc_late_fraction:.4f} + {margin:.4f}",
        ),
        Verdict(
            "no phase of a period of cycles wakes up later than the rest",
            pt.periodic_z <= K_PERIODIC,
            f"{pt.periodic_z:.1f} sigma (every {pt.periodic_period}th cycle from "
            f"{pt.periodic_phase}: +{pt.periodic_excess_us:.0f} us) vs {K_PERIODIC:g}",
        ),
        Verdict(
            "CPU time <= k x the traffic source's",
            pt.baseline != "traffic" or cpu_ratio(pt) <= K_CPU,
            f"{cpu_ratio(pt):.3f} vs {K_CPU:g}",
        ),
        Verdict(
            "no two SYNCs closer than half a period",
            pt.sync_closer_than_half == 0,
            f"{pt.sync_closer_than_half} intervals < {pt.period_us / 2:.0f} us",
        ),
        Verdict(
            "zero kernel drops",
            pt.kernel_drops == 0 and pt.bridge_own_drops == 0,
            f"kernel {pt.kernel_drops}, bridge {pt.bridge_own_drops}",
        ),
    ]
    if prof.assert_skips:
        g = max(pt.grid_periods, 1)
        m = late_margin(pt.missed_fraction, pt.cyc_late_fraction, g, pt.miss_factor)
        verdicts.append(
            Verdict(
                "missed fraction incl. skipped periods <= cyclictest's late fraction + margin",
                pt.missed_fraction <= pt.cyc_late_fraction + m,
                f"{pt.missed_fraction:.4f} vs {pt.cyc_late_fraction:.4f} + {m:.4f}",
            )
        )
    return verdicts


# The test-only regressions of tests/timing/regress_shim.cpp (`stewart-hil timing --inject`).
INJECTIONS = ("sched-other", "sleep", "compute", "mutex")


# One false alarm in this many healthy runs is what the CI's bounds are derived for
# (docs/timing-power.md, "False alarms").
FALSE_ALARM_RUNS = 200


def wake_z(pt: Point) -> float:
    """The late wake-up check's statistic in standard deviations: (controller - cyclictest -
    1/n) / sqrt(2 p (1 - p) f / n), the check passes while it is <= 3 (late_margin)."""
    n = max(pt.cycles, 1)
    p = max((pt.ctl_wake_late_fraction + pt.cyc_late_fraction) / 2.0, 1.0 / n)
    sigma = math.sqrt(2.0 * p * (1.0 - p) * max(pt.wake_miss_factor, 1.0) / n)
    return (pt.ctl_wake_late_fraction - pt.cyc_late_fraction - 1.0 / n) / sigma


def prediction_bound(x: np.ndarray, runs: int = FALSE_ALARM_RUNS) -> float:
    """One-sided upper prediction bound for the next of a normal sample like `x`, exceeded with
    probability 1/runs: mean + t(1 - 1/runs, N - 1) sd sqrt(1 + 1/N) (Student's t, so that the
    few runs' uncertainty of mean and sd is included)."""
    from scipy import stats

    n = x.size
    t = float(stats.t.ppf(1.0 - 1.0 / runs, n - 1))
    return float(np.mean(x) + t * np.std(x, ddof=1) * math.sqrt(1.0 + 1.0 / n))


def load_points(dirs: list[Path]) -> list[Point]:
    """The points of `stewart-hil timing` runs (their points.json), in order."""
    names = {f.name for f in Point.__dataclass_fields__.values() if f.init}
    out = []
    for d in dirs:
        f = d / "points.json" if d.is_dir() else d
        if not f.is_file():
            raise RigError(f"{f}: no points.json (the output directory of stewart-hil timing)")
        for raw in json.loads(f.read_text()):
            out.append(Point(**{k: v for k, v in raw.items() if k in names}))
    return out


def false_alarm_report(points: list[Point], k: float | None = None) -> str:
    """How often each check failed over repeated healthy runs, and the bounds that the runs'
    spread gives for one false alarm in FALSE_ALARM_RUNS (docs/timing-power.md, "False alarms").
    `k`: the p99 ratio bound to evaluate; None, each point's profile's."""
    ran = [p for p in points if not p.refused]
    lines = [f"{len(points)} points, {len(points) - len(ran)} did not run:"]
    for p in points:
        if p.refused:
            lines.append(f"  {p.name}: {p.refused}")
    if len(ran) < 3:
        return "\n".join(lines + ["too few points for a spread"])
    fails: dict[str, int] = {}
    for p in ran:
        for v in evaluate(p, k):
            fails[v.check] = fails.get(v.check, 0) + (not v.ok)
    k_text = "each point's profile's" if k is None else f"{k:g}"
    lines.append(f"checks failed, of {len(ran)} runs (K_P99 = {k_text}):")
    lines += [f"  {n} x {check}" for check, n in fails.items()]
    ratio = np.array([p.ctl_p99_us / p.cyc_p99_us for p in ran])
    log_r = np.log(ratio)
    k_bound = math.exp(prediction_bound(log_r))
    lines.append(
        f"p99 ratio: min {ratio.min():.2f}, median {np.median(ratio):.2f}, max {ratio.max():.2f};"
        f" log mean {log_r.mean():.3f}, sd {log_r.std(ddof=1):.3f}; 1-in-{FALSE_ALARM_RUNS} "
        f"bound (log-normal, prediction): {k_bound:.2f}"
    )
    z = np.array([wake_z(p) for p in ran])
    wake = np.array([p.ctl_wake_late_fraction for p in ran])
    base = np.array([p.cyc_late_fraction for p in ran])
    lines.append(
        f"late wake-ups: controller max {100 * wake.max():.2f} %, cyclictest max "
        f"{100 * base.max():.2f} %; z mean {z.mean():.2f}, sd {z.std(ddof=1):.2f}, max "
        f"{z.max():.2f}; 1-in-{FALSE_ALARM_RUNS} bound (normal, prediction): "
        f"{prediction_bound(z):.2f} (the check's: 3)"
    )
    pz = np.array([p.periodic_z for p in ran])
    lines.append(
        f"periodic excess: max {pz.max():.1f} sigma; 1-in-{FALSE_ALARM_RUNS} bound (normal, "
        f"prediction): {prediction_bound(pz):.1f} (the check's: {K_PERIODIC:g})"
    )
    cr = np.array([cpu_ratio(p) for p in ran])
    if np.all(np.isfinite(cr)) and np.all(cr > 0):
        lines.append(
            f"CPU time over the traffic source's: min {cr.min():.3f}, max {cr.max():.3f}; "
            f"1-in-{FALSE_ALARM_RUNS} bound (log-normal, prediction): "
            f"{math.exp(prediction_bound(np.log(cr))):.3f} (the check's: {K_CPU:g})"
        )
    missed = np.array([p.missed_fraction for p in ran])
    lines.append(
        f"missed incl. skipped (reported): median {100 * np.median(missed):.2f} %, max "
        f"{100 * missed.max():.2f} %; overruns median {np.median([p.overruns for p in ran]):.0f},"
        f" max {max(p.overruns for p in ran)}"
    )
    return "\n".join(lines)


def _pct(x: np.ndarray, q: float) -> float:
    return float(np.percentile(x, q)) if x.size else 0.0


# The baseline's traffic source runs one below the controller's priority: it preempts what the
# measured controller preempts (plant, bridge, logger when they share its CPU), and cyclictest
# (at the controller's priority) preempts it.
TRAFFIC_PRIORITY = PRIORITY - 1
BASELINES = ("traffic", "idle")
PHASES = ("before", "run", "after")
# The rig's processes whose CPU time is compared between the phases (docs/timing.md).
PROCESSES = ("controller", "plant", "bridge", "logger")


HEADER = (
    "| env | rate | load | bus | cycles | wake-up p50 / p99 / p99.9 [us]: controller | "
    "cyclictest | p99 ratio | SYNC jitter std / p1 / p99 [us] | TPDO after SYNC p50 / p99 [us]"
    " | compute p50 / p99 [us] | late wake-ups (cyclictest > T/2) | missed incl. skipped |"
    " late incl. TPDO |"
    " longest late run | overruns | bus load worst / observed | drops |"
)


def table_row(pt: Point) -> str:
    bus = "FD 1/5M" if pt.fd else "classic 1M"
    head = f"| {pt.env} | {pt.rate_hz:g} Hz | {'stress-ng' if pt.load else '-'} | {bus} |"
    if pt.refused:
        return head + f" {pt.refused} |" + " |" * 13
    ratio = pt.ctl_p99_us / pt.cyc_p99_us if pt.cyc_p99_us else float("inf")
    return (
        f"{head} {pt.cycles} | {pt.ctl_p50_us:.0f} / {pt.ctl_p99_us:.0f} / {pt.ctl_p999_us:.0f}"
        f" | {pt.cyc_p50_us:.0f} / {pt.cyc_p99_us:.0f} / {pt.cyc_p999_us:.0f} | {ratio:.2f} |"
        f" {pt.sync_jitter_std_us:.0f} / {pt.sync_jitter_p01_us:.0f} / "
        f"{pt.sync_jitter_p99_us:.0f} | {pt.tpdo_p50_us:.0f} / {pt.tpdo_p99_us:.0f} |"
        f" {pt.compute_p50_us:.0f} / {pt.compute_p99_us:.0f} |"
        f" {100 * pt.ctl_wake_late_fraction:.2f} % ({100 * pt.cyc_late_fraction:.2f} %) |"
        f" {100 * pt.missed_fraction:.2f} % |"
        f" {100 * pt.late_cycle_fraction:.2f} % |"
        f" {pt.longest_late_run} | {pt.overruns} |"
        f" {pt.bus_load_worst_percent:.1f} % / {pt.bus_load_observed_percent:.1f} % |"
        f" {pt.kernel_drops + pt.bridge_own_drops} |"
    )


ENV_HEADER = (
    "| point | baseline | frames/s before / run / after | CPU % before / run / after: "
    "controller | plant | bridge | logger |"
)


def env_row(pt: Point) -> str:
    """Frame rate and the processes' CPU time per phase: the baseline's environment next to
    the run's (the controller's column before and after is the traffic source's)."""

    def three(get: object) -> str:
        return " / ".join(get(ph) for ph in PHASES)  # type: ignore[operator]

    def fps(ph: str) -> str:
        return f"{pt.frames_per_s[ph]:.0f}" if ph in pt.frames_per_s else "-"

    def cpu(name: str) -> str:
        def one(ph: str) -> str:
            v = pt.cpu_percent.get(ph, {}).get(name)
            return "-" if v is None or math.isnan(v) else f"{v:.1f}"

        return three(one)

    cols = " | ".join(cpu(k) for k in PROCESSES)
    return f"| {pt.name} | {pt.baseline} | {three(fps)} | {cols} |"


def env_table(points: list[Point]) -> str:
    sep = "|---" * (ENV_HEADER.count("|") - 1) + "|"
    return "\n".join([ENV_HEADER, sep, *(env_row(p) for p in points)])


def table(points: list[Point]) -> str:
    sep = "|---" * (HEADER.count("|") - 1) + "|"
    return "\n".join([HEADER, sep, *(table_row(p) for p in points)])
