"""The raw CAN frames of a rig log (`CAN_RAW`, stewart_lcm.can_batch_t from stewart-can2lcm):
decoded with the DBC, turned into per-cycle bus timing, and exported as CSV or a can-utils log.

A cycle k is the window from SYNC k to SYNC k+1 (kernel receive timestamps of the bridge's
socket). In it: the TPDO1 of every drive (latency = its timestamp minus SYNC k's), the RPDO1 of
every drive (margin = SYNC k+1's timestamp minus the last RPDO's). The nominal period is the
0x1006 value the master wrote to the drives (SDO download on the bus), else the median interval.
"""

from __future__ import annotations

import csv
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from stewart_hil.logs import can_codec
from stewart_hil.paths import require

CAN_CHANNEL = "CAN_RAW"
FLAG_RTR, FLAG_EXT, FLAG_FD, FLAG_ERR, FLAG_BRS = 1, 2, 4, 8, 16
CAN_ERR_FLAG = 0x20000000  # linux/can.h: the error-frame bit of can_id
POSITION_M = 1e-7  # TPDO1 position_actual quantum [m] (stewart.dbc)


@dataclass
class Frames:
    """Every logged frame, sorted by kernel timestamp (arrays of shape (n,))."""

    ts_ns: np.ndarray  # kernel receive time, CLOCK_REALTIME [ns]
    cob_id: np.ndarray
    flags: np.ndarray
    data: list[bytes]
    seq: np.ndarray  # the bridge's frame sequence number
    kernel_drops: int = 0  # the bridge's counters, from its last message
    own_drops: int = 0
    messages: int = 0
    lost_messages: int = 0  # gaps in the bridge's message sequence seen in the log
    lost_frames: int = 0  # gaps in the bridge's frame sequence seen in the log

    @property
    def n(self) -> int:
        return int(self.ts_ns.size)


def frames_from_batches(batches: list) -> Frames:
    """The frames of decoded can_batch_t messages, sorted by kernel timestamp; counts the gaps."""
    batches = sorted(batches, key=lambda b: b.seq)
    rows = [
        (f.kernel_timestamp_ns, f.id, f.flags, bytes(f.data), f.seq)
        for b in batches
        for f in b.frames
    ]
    rows.sort(key=lambda r: (r[0], r[4]))
    seqs = np.array(sorted(r[4] for r in rows), dtype=np.int64)
    mseq = np.array([b.seq for b in batches], dtype=np.int64)
    last = batches[-1] if batches else None
    return Frames(
        ts_ns=np.array([r[0] for r in rows], dtype=np.int64),
        cob_id=np.array([r[1] for r in rows], dtype=np.int64),
        flags=np.array([r[2] for r in rows], dtype=np.int64),
        data=[r[3] for r in rows],
        seq=np.array([r[4] for r in rows], dtype=np.int64),
        kernel_drops=int(last.kernel_drops) if last else 0,
        own_drops=int(last.own_drops) if last else 0,
        messages=len(batches),
        lost_messages=int(mseq[-1] - mseq[0] + 1 - mseq.size) if mseq.size else 0,
        # Frame numbers are contiguous from 0: a missing number is a frame the log lacks.
        lost_frames=int(seqs[-1] + 1 - seqs.size) if seqs.size else 0,
    )


def decode(fr: Frames, i: int) -> tuple[str, dict]:
    """Frame i decoded by the DBC-based codec: (kind, fields); ("?", {"error": ...}) if not
    one of the rig's frames."""
    return decode_frame(int(fr.cob_id[i]), int(fr.flags[i]), fr.data[i])


def decode_frame(cob_id: int, flags: int, data: bytes) -> tuple[str, dict]:
    """One frame (its can_frame_t flags) decoded as `decode` does."""
    try:
        return can_codec.decode(
            cob_id,
            data,
            fd=bool(flags & FLAG_FD),
            rtr=bool(flags & FLAG_RTR),
            ext=bool(flags & FLAG_EXT),
            err=bool(flags & FLAG_ERR),
        )
    except can_codec.CodecError as e:
        return "?", {"error": e.error}


@dataclass
class Cycles:
    """Per-cycle bus timing; row k is the window from SYNC k to SYNC k+1."""

    period_s: float  # nominal SYNC period
    period_source: str  # "0x1006" or "median"
    sync_ts_ns: np.ndarray  # (m,)
    sync_counter: np.ndarray  # (m,)
    interval_ns: np.ndarray  # (m-1,) SYNC k+1 - SYNC k
    n_tpdo: np.ndarray  # (m-1,) TPDO1 frames in the window
    tpdo_last_ns: np.ndarray  # (m-1,) last TPDO1 after SYNC k; -1 if not all drives answered
    rpdo_margin_ns: np.ndarray  # (m-1,) SYNC k+1 - last RPDO1; -1 if not every drive got one
    position_m: np.ndarray  # (m-1, drives) TPDO1 position; nan if missing
    force_per_mille: np.ndarray  # (m-1, drives) RPDO1 target force; nan if missing
    drives: list[int] = field(default_factory=list)  # node ids, column order


def _period_from_sdo(fr: Frames) -> float | None:
    for i in range(fr.n):
        cob = int(fr.cob_id[i])
        if 0x601 <= cob <= 0x67F and fr.data[i][:1] and fr.data[i][1:4] == b"\x06\x10\x00":
            kind, f = decode(fr, i)
            if kind == "sdo" and f.get("sdo") == "download" and f["value"] > 0:
                return f["value"] * 1e-6  # 0x1006 is in us
    return None


def cycles(fr: Frames) -> Cycles:
    """Splits the bus into SYNC windows and measures TPDO latency and RPDO margin in each."""
    plain = (fr.flags & (FLAG_ERR | FLAG_RTR | FLAG_EXT)) == 0
    lens = np.array([len(d) for d in fr.data], dtype=np.int64)
    is_sync = plain & (fr.cob_id == 0x080) & (lens == 1)
    is_tpdo = plain & (fr.cob_id > 0x180) & (fr.cob_id <= 0x1FF) & (lens == 6)
    is_rpdo = plain & (fr.cob_id > 0x200) & (fr.cob_id <= 0x27F) & (lens == 4)
    drives = sorted({int(c) - 0x180 for c in fr.cob_id[is_tpdo]})
    col = {node: j for j, node in enumerate(drives)}
    s_idx = np.flatnonzero(is_sync)
    sync_ts = fr.ts_ns[s_idx]
    m = max(s_idx.size - 1, 0)
    n_tpdo = np.zeros(m, dtype=np.int64)
    tpdo_last = np.full(m, -1, dtype=np.int64)
    rpdo_margin = np.full(m, -1, dtype=np.int64)
    pos = np.full((m, len(drives)), np.nan)
    force = np.full((m, len(drives)), np.nan)
    for k in range(m):
        lo, hi = s_idx[k] + 1, s_idx[k + 1]
        seen_t: set[int] = set()
        seen_r: set[int] = set()
        last_t = last_r = 0
        for i in range(lo, hi):
            if is_tpdo[i]:
                node = int(fr.cob_id[i]) - 0x180
                n_tpdo[k] += 1
                seen_t.add(node)
                last_t = max(last_t, int(fr.ts_ns[i]))
                if node in col:
                    pos[k, col[node]] = int.from_bytes(fr.data[i][2:6], "little", signed=True)
            elif is_rpdo[i]:
                node = int(fr.cob_id[i]) - 0x200
                seen_r.add(node)
                last_r = max(last_r, int(fr.ts_ns[i]))
                if node in col:
                    force[k, col[node]] = int.from_bytes(fr.data[i][2:4], "little", signed=True)
        if drives and seen_t >= set(drives):
            tpdo_last[k] = last_t - int(sync_ts[k])
        if drives and seen_r >= set(drives):
            rpdo_margin[k] = int(sync_ts[k + 1]) - last_r
    interval = np.diff(sync_ts)
    period = _period_from_sdo(fr)
    source = "0x1006"
    if period is None:
        period = float(np.median(interval)) * 1e-9 if interval.size else 0.0
        source = "median"
    return Cycles(
        period_s=period,
        period_source=source,
        sync_ts_ns=sync_ts,
        sync_counter=np.array([fr.data[i][0] for i in s_idx], dtype=np.int64),
        interval_ns=interval,
        n_tpdo=n_tpdo,
        tpdo_last_ns=tpdo_last,
        rpdo_margin_ns=rpdo_margin,
        position_m=pos * POSITION_M,
        force_per_mille=force,
        drives=drives,
    )


def _pct(x: np.ndarray, q: float) -> float:
    return float(np.percentile(x, q)) if x.size else 0.0


def bus_summary(fr: Frames, c: Cycles, lockstep: bool = False) -> dict:
    """The bus figures of the report (all from kernel timestamps of the bridge's socket). A
    `lockstep` run's SYNC intervals are its loop's pace (SYNC k+1 once cycle k's TPDOs are in):
    given as intervals, not as jitter about a period no clock keeps."""
    kinds: dict[str, int] = {}
    for i in range(fr.n):
        k = decode(fr, i)[0]
        kinds[k] = kinds.get(k, 0) + 1
    period_ns = c.period_s * 1e9
    jitter = (c.interval_ns - period_ns) / 1e3 if period_ns > 0 else np.zeros(0)
    t_ok = c.tpdo_last_ns[c.tpdo_last_ns >= 0] / 1e3
    r_ok = c.rpdo_margin_ns[c.rpdo_margin_ns >= 0] / 1e3
    windows = int(c.n_tpdo.size)
    out = {
        "frames": fr.n,
        "frames_by_kind": dict(sorted(kinds.items())),
        "bridge_messages": fr.messages,
        "bridge_kernel_drops": fr.kernel_drops,
        "bridge_own_drops": fr.own_drops,
        "frames_missing_from_log": fr.lost_frames,
        "messages_missing_from_log": fr.lost_messages,
        "syncs": int(c.sync_ts_ns.size),
        "sync_period_nominal_ms": c.period_s * 1e3,
        "sync_period_source": c.period_source,
        "sync_interval_mean_ms": float(np.mean(c.interval_ns)) / 1e6 if c.interval_ns.size else 0.0,
        "tpdo_last_after_sync_p50_us": _pct(t_ok, 50),
        "tpdo_last_after_sync_p99_us": _pct(t_ok, 99),
        "cycles_without_all_tpdos": int(windows - t_ok.size),
        "rpdo_margin_before_next_sync_p50_us": _pct(r_ok, 50),
        "rpdo_margin_before_next_sync_p01_us": _pct(r_ok, 1),
        "cycles_without_all_rpdos": int(windows - r_ok.size),
        "drives": c.drives,
    }
    if lockstep:
        out["sync_interval_p01_ms"] = _pct(c.interval_ns, 1) / 1e6
        out["sync_interval_p99_ms"] = _pct(c.interval_ns, 99) / 1e6
    else:
        out["sync_jitter_std_us"] = float(np.std(jitter)) if jitter.size else 0.0
        out["sync_jitter_p01_us"] = _pct(jitter, 1)
        out["sync_jitter_p50_us"] = _pct(jitter, 50)
        out["sync_jitter_p99_us"] = _pct(jitter, 99)
        out["sync_closer_than_half_period"] = int(np.sum(c.interval_ns < period_ns / 2))
    return out


def bus_text(b: dict) -> list[str]:
    """The bus lines of the printed summary."""
    return [
        f"bus (kernel timestamps, CAN_RAW): {b['frames']} frames, {b['syncs']} SYNCs; bridge "
        f"kernel drops {b['bridge_kernel_drops']}, own drops {b['bridge_own_drops']}, frames "
        f"missing from the log {b['frames_missing_from_log']}",
        (
            f"SYNC interval (lockstep: the loop's pace, not jitter): mean "
            f"{b['sync_interval_mean_ms']:.3f} ms, p1 {b['sync_interval_p01_ms']:.3f} ms, p99 "
            f"{b['sync_interval_p99_ms']:.3f} ms of wall time for "
            f"{b['sync_period_nominal_ms']:.3f} ms of trajectory ({b['sync_period_source']})"
            if "sync_interval_p01_ms" in b
            else f"SYNC interval: nominal {b['sync_period_nominal_ms']:.3f} ms "
            f"({b['sync_period_source']}), mean {b['sync_interval_mean_ms']:.4f} ms; jitter std "
            f"{b['sync_jitter_std_us']:.1f} us, p1 {b['sync_jitter_p01_us']:.1f} us, p99 "
            f"{b['sync_jitter_p99_us']:.1f} us; closer than half a period: "
            f"{b['sync_closer_than_half_period']}"
        ),
        f"last TPDO after SYNC: p50 {b['tpdo_last_after_sync_p50_us']:.0f} us, p99 "
        f"{b['tpdo_last_after_sync_p99_us']:.0f} us ({b['cycles_without_all_tpdos']} cycles "
        f"without all); RPDO margin before the next SYNC: p50 "
        f"{b['rpdo_margin_before_next_sync_p50_us']:.0f} us, p1 "
        f"{b['rpdo_margin_before_next_sync_p01_us']:.0f} us",
    ]


def plots(c: Cycles, out: Path, lockstep: bool = False) -> list[Path]:
    """sync_jitter.png (a histogram) and bus_timing.png (per-cycle timing and the RPDO forces);
    `lockstep`: the SYNC intervals are the pace of the lockstep loop, not a clock's jitter, and
    the histogram is sync_pace.png."""
    matplotlib = require("matplotlib", "plots")

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    paths = []
    period_ns = c.period_s * 1e9
    jitter = (c.interval_ns - period_ns) / 1e3
    fig, ax = plt.subplots(figsize=(7, 4))
    ax.hist(jitter, bins=80)
    ax.set_yscale("log")
    ax.set_xlabel(f"SYNC interval - {c.period_s * 1e3:g} ms [us]")
    ax.set_ylabel("intervals")
    ax.set_title(
        f"SYNC intervals of a lockstep run ({jitter.size}, kernel timestamps): the loop's pace, "
        "not jitter"
        if lockstep
        else f"SYNC jitter ({jitter.size} intervals, kernel timestamps)",
        fontsize=9 if lockstep else None,
    )
    fig.tight_layout()
    paths.append(out / ("sync_pace.png" if lockstep else "sync_jitter.png"))
    fig.savefig(paths[-1], dpi=110)
    plt.close(fig)

    t = (c.sync_ts_ns[:-1] - c.sync_ts_ns[0]) / 1e9 if c.sync_ts_ns.size > 1 else np.zeros(0)
    fig, ax = plt.subplots(3, 1, figsize=(9, 8), sharex=True)
    ok = c.tpdo_last_ns >= 0
    ax[0].plot(t[ok], c.tpdo_last_ns[ok] / 1e3, lw=0.6, label="last TPDO1 after SYNC")
    ok = c.rpdo_margin_ns >= 0
    ax[0].plot(t[ok], c.rpdo_margin_ns[ok] / 1e3, lw=0.6, label="RPDO1 margin before next SYNC")
    ax[0].set_ylabel("[us]")
    ax[0].legend(fontsize=7)
    ax[1].plot(t, jitter, lw=0.6)
    ax[1].set_ylabel("SYNC jitter [us]")
    for j, node in enumerate(c.drives):
        ax[2].plot(t, c.force_per_mille[:, j], lw=0.7, label=f"node {node}")
    ax[2].set_ylabel("RPDO1 target force [per-mille]")
    ax[2].set_xlabel("t since the first SYNC [s]")
    ax[2].legend(ncol=6, fontsize=7)
    fig.tight_layout()
    paths.append(out / "bus_timing.png")
    fig.savefig(paths[-1], dpi=110)
    plt.close(fig)
    return paths


def candump_line(fr: Frames, i: int, iface: str) -> str:
    """Frame i in can-utils' log format (candump -l), which canplayer replays."""
    fl, cob, d = int(fr.flags[i]), int(fr.cob_id[i]), fr.data[i]
    ts = int(fr.ts_ns[i])
    stamp = f"({ts // 1_000_000_000}.{(ts % 1_000_000_000) // 1000:06d})"
    if fl & FLAG_ERR:
        ident = f"{cob | CAN_ERR_FLAG:08X}"
    elif fl & FLAG_EXT:
        ident = f"{cob:08X}"
    else:
        ident = f"{cob:03X}"
    if fl & FLAG_FD:
        return f"{stamp} {iface} {ident}##{1 if fl & FLAG_BRS else 0}{d.hex().upper()}"
    if fl & FLAG_RTR:
        return f"{stamp} {iface} {ident}#R{len(d) if len(d) else ''}"
    return f"{stamp} {iface} {ident}#{d.hex().upper()}"


def write_candump(fr: Frames, path: Path, iface: str = "vcan0") -> int:
    """Writes every frame as a can-utils log; returns the number of lines."""
    path.parent.mkdir(parents=True, exist_ok=True)
    with path.open("w") as f:
        for i in range(fr.n):
            f.write(candump_line(fr, i, iface) + "\n")
    return fr.n


def write_csv(fr: Frames, c: Cycles, out: Path) -> list[Path]:
    """frames.csv (every frame, decoded) and cycles.csv (per SYNC window) into `out`."""
    out.mkdir(parents=True, exist_ok=True)
    fpath, cpath = out / "frames.csv", out / "cycles.csv"
    with fpath.open("w", newline="") as f:
        w = csv.writer(f)
        w.writerow(
            ["kernel_ts_ns", "bridge_seq", "cob_id", "flags", "len", "data_hex", "kind", "fields"]
        )
        for i in range(fr.n):
            kind, fields = decode(fr, i)
            w.writerow(
                [
                    int(fr.ts_ns[i]),
                    int(fr.seq[i]),
                    f"0x{int(fr.cob_id[i]):03x}",
                    int(fr.flags[i]),
                    len(fr.data[i]),
                    fr.data[i].hex(),
                    kind,
                    " ".join(f"{k}={v}" for k, v in fields.items()),
                ]
            )
    with cpath.open("w", newline="") as f:
        w = csv.writer(f)
        w.writerow(
            [
                "sync_ts_ns",
                "sync_counter",
                "interval_ns",
                "n_tpdo",
                "tpdo_last_after_sync_ns",
                "rpdo_margin_ns",
            ]
            + [f"position_m_{n}" for n in c.drives]
            + [f"force_per_mille_{n}" for n in c.drives]
        )
        for k in range(c.interval_ns.size):
            w.writerow(
                [
                    int(c.sync_ts_ns[k]),
                    int(c.sync_counter[k]),
                    int(c.interval_ns[k]),
                    int(c.n_tpdo[k]),
                    int(c.tpdo_last_ns[k]),
                    int(c.rpdo_margin_ns[k]),
                ]
                + [repr(float(v)) for v in c.position_m[k]]
                + [repr(float(v)) for v in c.force_per_mille[k]]
            )
    return [fpath, cpath]
