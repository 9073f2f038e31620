"""A fault case (what is injected, what must be seen: Expect, Refusal, Case) and the
measured Result of one run of it."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from .settings import AT_SYNC, LONGEST_TOLERANCE


@dataclass
class Expect:
    """What the case must show. `cause`: the supervisor's latched fault ("" = no reaction,
    "any" = a reaction, whichever fault the first cycle shows);
    `latency`: (lo, hi) cycles from the first affected cycle to the latch, inclusive."""

    cause: str = ""
    latency: tuple[int, int] | None = None
    why: str = ""  # the derivation of the bound, for the table and the test
    # controller summary key >= value; APPLIED: >= the bridge's rule applications
    counters: dict[str, int] = field(default_factory=dict)
    recover: bool = False  # a fault reset after the injection ended brings the rig back
    # The drives react on their own (their consumer of the master's heartbeat, 0x6007): each
    # times out (once per loss of the master), quick stops, closes its brake and disables.
    drives_react: bool = False
    # each of the six drives' counters in the plant summary >= value (e.g. sync_timeouts)
    drive_counters: dict[str, int] = field(default_factory=dict)
    # the platform origin's largest distance from its pose at the latching SYNC [um], and its
    # derivation (stop_bound_um), or without a bound the reason (UNBOUNDED)
    excursion_um: float | None = None
    excursion_why: str = ""
    # A stop the drives take on their own: the longest time [s] they hold their last forces
    # after the excursion's start (open_loop_bound_um gives the run's X from it), and whether
    # the excursion counts that time (False: the plant's figure, from each leg's own stop).
    open_loop_s: float | None = None
    open_loop_counted: bool = True
    # The node whose power stage goes off (STO, a reset): its free leg's speed when its brake
    # closes must be what the model gives for the brake's closing time (free_leg_band).
    free_leg: int | None = None
    # A drift the master cannot see (case 16): (node, its total drift [m]). The law follows the
    # drifting measurement, so that leg's true length moves by minus the drift, the lengths the
    # controller measures do not, and the platform goes where the model's forward kinematics
    # puts the drifted lengths (drift_effect measures all three).
    drift: tuple[int, float] | None = None


@dataclass
class Refusal:
    """A bad setpoint file the controller must refuse before it starts: exit code 2 and every
    string of `expect` (the file's line and the reason) in its message."""

    what: str
    csv: str
    expect: list[str]
    rig: dict[str, str] = field(default_factory=dict)


@dataclass
class Case:
    number: str
    name: str
    injection: str
    expect: Expect
    rules: str = ""
    trajectory: str = "hold"
    duration_s: float = 3.0
    rig: dict[str, str] = field(default_factory=dict)
    scenario: str = ""
    signal: tuple[str, int, float, float] | None = None  # (process, signal, at_s, resume_after_s)
    # A command on the guest's bus at at_s and its undo after_s later (at_s, cmd, after_s, undo):
    # the interface down and up, a TX queue discipline that fills
    action: tuple[float, list[str], float, list[str]] | None = None
    refusals: list[Refusal] = field(default_factory=list)  # refused before start: no rig run
    settle_s: float = 0.0  # the plant runs on this long after the controller ended
    # lockstep where timing is not what the case tests: the controller waits for each cycle's
    # TPDOs (a missing one for 1 s) and the plant integrates one period per SYNC, so the guest's
    # stalls change no number (in realtime they made healthy runs react: Result.invalid)
    clock: str = "lockstep"


@dataclass
class Result:
    case: Case
    first_cycle: int | None = None  # the cycle of the first affected frame
    latched_cycle: int | None = None
    cause: str = ""
    latency: int | None = None  # latched - first
    safe_cycles: float | None = None  # from the latch until every drive held or disabled
    truth_missing: int = 0  # cycles without a plant truth sample in the log (missing_truth)
    excursion_um: float | None = None  # platform origin from where the reaction began
    excursion_mrad: float | None = None
    # X [um] and its derivation: the case's (Expect.excursion_um), or an open loop's from this
    # run's motion before the fault (open_loop_bound_um)
    bound_um: float | None = None
    bound_why: str = ""
    # Expect.free_leg: its leg's speed when its brake closed (plant summary) and the band
    # (free_leg_band, widened by the run's own motion at rest) [m/s], with its derivation
    free_leg_speed: float | None = None
    free_leg_band: tuple[float, float] | None = None
    free_leg_why: str = ""
    brake_slips: int = 0
    # Expect.drift (drift_effect): the changes [m] of the drifting leg's true and measured
    # lengths and the largest of the other legs' true ones, each with its tolerance [m], the
    # origin's true shift and the model's [m], the pose component furthest off the model's
    # and its tolerance [m or rad]; None where the run has too few cycles before or after
    drift: dict[str, float] | None = None
    recovered: bool | None = None
    kernel_drops: int = 0
    applied: int = 0  # bridge rule applications
    controller: dict = field(default_factory=dict)
    plant: dict = field(default_factory=dict)
    bridge: dict = field(default_factory=dict)
    problems: list[str] = field(default_factory=list)  # expectation not met
    out: Path | None = None

    attempts: int = 1  # runs it took to get one that was healthy up to the injection
    action_slack: int = 0  # SYNCs sent while the case's command ran (it acts somewhere in it)
    refused: int = 0  # refusals met (of case.refusals)

    @property
    def ok(self) -> bool:
        return not self.problems

    last_cycle: int | None = None  # the cycle of the last affected frame

    @property
    def invalid(self) -> bool:
        """The rig reacted before the fault was injected (or before a rule's window, so that
        nothing was injected), or, where the fault is within a tolerance, more than
        LONGEST_TOLERANCE cycles after its last frame: the guest degraded the run (overruns, late
        TPDOs) and nothing about the case can be measured from it."""
        if self.latched_cycle is None:
            return False
        if self.first_cycle is None:
            # Nothing was injected although the case has rules: the rig had reacted before
            # their window (they act on SYNCs from AT_SYNC on, and a reacting rig's frames
            # stop matching some of them).
            return bool(self.case.rules) and self.applied == 0 and self.latched_cycle < AT_SYNC
        if self.latched_cycle < self.first_cycle:
            return True
        last = self.last_cycle if self.last_cycle is not None else self.first_cycle
        return not self.case.expect.cause and self.latched_cycle > last + LONGEST_TOLERANCE
