"""The `stewart-hil` command: one module per subcommand behind a small argparse front end."""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
from pathlib import Path

from stewart_hil.build import BuildError
from stewart_hil.experiments.budget import BudgetError
from stewart_hil.experiments.sweep import SweepError
from stewart_hil.logs.report import LogError
from stewart_hil.model import ModelCommandError
from stewart_hil.paths import RESULTS_DIR, MissingBinaryError, MissingDependencyError, binary
from stewart_hil.provenance import version
from stewart_hil.rig.drives import DrivesError
from stewart_hil.rig.interface import InterfaceError
from stewart_hil.rig.netns import NetnsError
from stewart_hil.rig.processes import RigError
from stewart_hil.rig.vcan import VcanError
from stewart_hil.rig.vm import VmError


class _Help(argparse.HelpFormatter):
    """Help that shows an option's default where it has one and its text does not say it."""

    def _get_help_string(self, action: argparse.Action) -> str:
        text = action.help or ""
        d = action.default
        if d in (None, False, argparse.SUPPRESS) or d == [] or "default" in text:
            return text
        if action.option_strings or action.nargs in (argparse.OPTIONAL, argparse.ZERO_OR_MORE):
            return text + " (default: %(default)s)"
        return text


def _adder(sub: argparse._SubParsersAction) -> object:
    """add(name, help=..., ...): a subcommand whose --help starts with its one-line help and
    shows its options' defaults (_Help)."""

    def add(name: str, help: str, **kw: object) -> argparse.ArgumentParser:  # noqa: A002
        return sub.add_parser(
            name,
            help=help,
            description=help[0].upper() + help[1:] + ".",
            formatter_class=_Help,
            **kw,
        )

    return add


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="stewart-hil",
        description="Stewart-Gough HIL rig: demo, tests and tools.",
        epilog="Examples: ./hil demo; ./hil test; ./hil test --quick; ./hil model ik --pose "
        "0 0 0.395 0 0 0",
    )
    p.add_argument("--version", action="version", version=f"stewart-hil {version()}")
    sub = p.add_subparsers(dest="command", required=True, metavar="COMMAND")
    add = _adder(sub)
    demo = add("demo", help="the rig's main job: the circle on the whole rig")
    demo.add_argument("--out", help="output directory (default: results/demo/<time>)")
    demo.add_argument(
        "--outer-loop", choices=("lqr", "pd"), help="lqr or pd (default: the rig file's)"
    )
    demo.add_argument(
        "--clock",
        choices=("auto", "realtime", "lockstep"),
        default="auto",
        help="auto: realtime with native vcan, lockstep in the TCG guest",
    )
    demo.add_argument(
        "--no-animate", action="store_true", help="skip the animation of the platform"
    )
    md = add("model-demo", help="the model alone: open loop and leg springs")
    md.add_argument("--out", help="output directory (default: results/model-demo/<time>)")
    run = add("run", help="plant, controller and LCM logger on vcan; summary, log, plots")
    run.add_argument(
        "--trajectory", default="circle", help="hold, circle, step or a trajectory FILE"
    )
    run.add_argument(
        "--outer-loop", choices=("lqr", "pd"), help="lqr or pd (default: the rig file's)"
    )
    run.add_argument("--duration", type=float, default=4.0, help="seconds of trajectory time [s]")
    run.add_argument(
        "--clock",
        choices=("auto", "realtime", "lockstep"),
        default="auto",
        help="auto: realtime with native vcan, lockstep in the TCG guest",
    )
    run.add_argument("--rate", type=float, help="control rate [Hz] (default: the rig file's)")
    run.add_argument("--config", type=Path, help="rig file (default: config/rig.toml)")
    run.add_argument("--scenario", type=Path, help="plant scenario (config/scenarios/*.toml)")
    run.add_argument(
        "--faults",
        type=Path,
        help="fault rules (docs/fault-bridge.md): the plant on vcan1, stewart-faultbridge between",
    )
    run.add_argument("--out", type=Path, help="output directory (default: results/run/<time>)")
    run.add_argument(
        "--no-plots",
        action="store_true",
        help="summary, log and CSV without the PNGs (about 100 s less per run in the TCG guest)",
    )
    run.add_argument(
        "--can",
        metavar="IFACE",
        help="run here on this CAN interface (checked: exists, up, CAN, the rig file's bitrate); "
        "default: the rig's own vcan0, in the test guest or a namespace where needed",
    )
    run.add_argument(
        "--drives",
        choices=("plant", "external"),
        default="plant",
        help="plant: stewart-plant emulates the drives (default); external: drives the rig does "
        "not start, on --can (or the rig file's bus.interface): no plant, no guest, no namespace",
    )
    run.add_argument(
        "--configure-only",
        action="store_true",
        help="stewart-controller --configure-only on the interface: boot, SDO plan with "
        "read-back, NMT start, no enable; one JSON line per node",
    )
    flt = add("faults", help="the fault catalog: each case injected, measured, one table and plots")
    flt.add_argument("--cases", help="comma-separated case numbers (default: all)")
    flt.add_argument("--out", type=Path, help="output directory (default: results/faults/<time>)")
    flt.add_argument(
        "--write-docs", action="store_true", help="replace docs/fault-catalog.md's catalog table"
    )
    flt.add_argument(
        "--repeat", type=int, default=1, help="run each case this many times (false alarms)"
    )
    soak = add("soak", help="the realtime rig for minutes: lost frames, unexplained reactions")
    soak.add_argument(
        "--duration", type=float, default=300.0, help="seconds of trajectory time (the circle) [s]"
    )
    soak.add_argument("--out", type=Path, help="output directory (default: results/soak/<time>)")
    soak.add_argument(
        "--clock",
        choices=["realtime", "lockstep"],
        default="realtime",
        help="realtime (default; reactions must be explained by a stall) or lockstep (none)",
    )
    rep = add("report", help="summary, plots and table of a rig run's LCM log")
    rep.add_argument("log", type=Path)
    rep.add_argument("--out", type=Path, help="output directory (default: the log's)")
    rep.add_argument(
        "--animate",
        action="store_true",
        help="also render the platform (animation.mp4 with ffmpeg, else animation.gif)",
    )
    rep.add_argument(
        "--seconds", type=float, help="with --animate: only the first S seconds of the run"
    )
    exp = add(
        "export",
        help="a rig log's decoded series as CSV, its frames as a candump log, or all as MCAP",
    )
    exp.add_argument("log", type=Path)
    exp.add_argument(
        "--csv-dir", type=Path, metavar="DIR", help="write frames/cycles/telemetry CSV here"
    )
    exp.add_argument(
        "--candump", type=Path, metavar="FILE", help="write a can-utils log (canplayer)"
    )
    exp.add_argument(
        "--can", default="vcan0", metavar="IFACE", help="interface name in the candump log"
    )
    exp.add_argument(
        "--mcap", type=Path, metavar="FILE", help="write every message as MCAP (Foxglove)"
    )
    drv = add("drives", help="real drives: probe them (read only), check a vendor EDS")
    dsub = drv.add_subparsers(dest="drives_command", required=True, metavar="COMMAND")
    dadd = _adder(dsub)
    prb = dadd(
        "probe",
        help="read each drive's identity, modes, scaling and NMT state by SDO (writes nothing)",
    )
    prb.add_argument("--can", required=True, metavar="IFACE", help="CAN interface (can0, vcan0)")
    prb.add_argument("--nodes", default="1-6", help="node IDs: 1-6, 1,3,5 (default 1-6)")
    prb.add_argument("--config", type=Path, help="rig file: the bitrate the interface must have")
    prb.add_argument("--json", action="store_true", help="one JSON object per node")
    prb.add_argument(
        "--rig-fragment",
        action="store_true",
        help="also the [drive]/[legs] keys the values give, and what must still be measured",
    )
    prb.add_argument(
        "--feed-unit-m",
        type=float,
        help="with --rig-fragment: the unit of the feed constant 0x6092 in metres (manual)",
    )
    prb.add_argument(
        "--timeout", type=float, default=0.5, help="SDO answer timeout per request [s]"
    )
    chk = dadd("check", help="a vendor EDS/DCF against every row of the master's SDO plan")
    chk.add_argument("--eds", type=Path, required=True, help="the drive's EDS or DCF")
    chk.add_argument("--config", type=Path, help="rig file (default: config/rig.toml)")
    chk.add_argument("--dcf", type=Path, metavar="DIR", help="write node<N>.dcf per node here")
    test = add("test", help="every test tier with one summary")
    test.add_argument("--quick", action="store_true", help="default preset only, no ASan build")
    test.add_argument("--preset", action="append", help="run only this preset (repeatable)")
    test.add_argument("--no-lint", action="store_true", help="skip ruff and clang-format")
    test.add_argument("--no-hil", action="store_true", help="skip the HIL tier (never in CI)")
    test.add_argument("pytest_args", nargs="*", help="extra pytest arguments (after --)")
    vm = add("vm", help="run CMD in the QEMU test guest (vcan0 and LCM ready)")
    vm.add_argument("--kvm", choices=("auto", "on", "off"), default="auto")
    vm.add_argument("--rwdir", action="append", default=[], help="writable dir (default results/)")
    vm.add_argument("cmd", nargs=argparse.REMAINDER, help="-- CMD [ARGS...]")
    vcan = add("vcan", help="create or remove a native vcan interface")
    vcan.add_argument("action", choices=("up", "down"))
    vcan.add_argument("--can", default="vcan0", metavar="IFACE", help="the interface")
    vcan.add_argument("--fd", action="store_true", help="CAN FD MTU (72)")
    busload = add("busload", help="worst-case bus load of the rig's cycle")
    # The flags and defaults of stewart-busload, which this prints in words.
    busload.add_argument("--drive-count", type=int, default=6, help="number of drives")
    busload.add_argument("--rate", type=float, default=500.0, help="cycle rate [Hz]")
    busload.add_argument("--bitrate", type=float, default=1e6, help="nominal bit rate [bit/s]")
    busload.add_argument("--fd", action="store_true", help="PDOs as CAN FD frames")
    busload.add_argument(
        "--data-bitrate", type=float, default=0.0, help="CAN FD data bit rate [bit/s]"
    )
    busload.add_argument("--tpdo2", action="store_true", help="add TPDO2 (velocity, force)")
    busload.add_argument("--tpdo2-every", type=int, default=1, help="TPDO2 every N SYNCs")
    busload.add_argument("--heartbeat-ms", type=float, default=100.0, help="heartbeat period [ms]")
    busload.add_argument("--ceiling", type=float, default=70.0, help="load ceiling [%%]")
    bud = add("budget", help="the circle's tracking error budget, effect by effect (SIL)")
    bud.add_argument(
        "--outer-loop", choices=("lqr", "pd"), help="lqr or pd (default: the rig file's)"
    )
    bud.add_argument("--rate", type=float, help="control rate [Hz] (default: the rig file's)")
    swp = add("sweep", help="many SIL runs over a grid or random sample, in parallel")
    swp.add_argument(
        "--param",
        action="append",
        default=[],
        metavar="NAME=V1,V2,...",
        help="a grid axis: a rig-file key, payload_kg, inertia_scale, trajectory, "
        "outer_loop or duration_s (repeat for more axes)",
    )
    swp.add_argument(
        "--range",
        action="append",
        default=[],
        metavar="NAME=LO:HI",
        help="a sampled parameter (with --samples)",
    )
    swp.add_argument("--samples", type=int, default=0, help="random runs over the --range's")
    swp.add_argument("--seed", type=int, default=1, help="seed of the random sample")
    swp.add_argument("--jobs", type=int, help="local processes (default: all cores)")
    swp.add_argument(
        "--cluster",
        metavar="ADDRESS",
        help="submit to the Dask distributed scheduler at ADDRESS (tcp://host:port)",
    )
    swp.add_argument("--out", help="output directory (default: results/sweep/<time>)")
    paper = add("paper", help="regenerate the seed paper's experiments (SIL)")
    paper.add_argument("--out", help="output directory (default: results/paper)")
    bench = add("bench", help="build the release preset and run the benchmarks")
    bench.add_argument("--repetitions", type=int, default=10)
    tim = add("timing", help="the rig's timing next to cyclictest, per rate (docs/timing.md)")
    tim.add_argument("--rates", default="100,250,500,1000", help="SYNC rates [Hz], comma separated")
    tim.add_argument("--load", action="store_true", help="each rate also under stress-ng CPU load")
    tim.add_argument("--fd", action="store_true", help="CAN FD bus (1 / 5 Mbit/s)")
    tim.add_argument(
        "--duration", type=float, default=10.0, help="seconds of trajectory time per point [s]"
    )
    tim.add_argument("--out", type=Path, help="output directory (default: results/timing/<time>)")
    tim.add_argument("--repeat", type=int, default=1, help="measure each point this many times")
    tim.add_argument(
        "--stall-every",
        type=int,
        default=0,
        help="negative control: stewart-stall takes the controller's CPU 1.5 periods every N",
    )
    tim.add_argument(
        "--baseline",
        choices=("traffic", "idle"),
        default="traffic",
        help="cyclictest's environment: the rig's traffic from a lower-priority controller "
        "(default), or no master on the bus (for comparison)",
    )
    tst = add(
        "timing-stats",
        help="false alarms of the timing checks over repeated `timing` runs (docs/timing.md)",
    )
    tst.add_argument("dirs", nargs="+", type=Path, help="output directories of stewart-hil timing")
    tst.add_argument("--k", type=float, help="the p99 ratio bound to evaluate (default K_P99)")
    b2l = add("bench-can2lcm", help="throughput of the CAN->LCM bridge on vcan")
    b2l.add_argument("--out", type=Path, help="output directory (default: results/bench-can2lcm/)")
    model = add("model", help="run stewart-model of the build under test")
    model.add_argument("args", nargs=argparse.REMAINDER)
    return p


def main(argv: list[str] | None = None) -> int:
    """Entry point of the console script; returns the exit code."""
    from stewart_hil.paths import restore_stop_signals

    restore_stop_signals()
    args = _parser().parse_args(argv)
    try:
        if args.command == "demo":
            from stewart_hil.experiments.demo import run_demo

            return run_demo(
                Path(args.out) if args.out else None,
                args.outer_loop,
                args.clock,
                animate=not args.no_animate,
            )
        if args.command == "model-demo":
            from stewart_hil.experiments.demo import run_model_demo

            run_model_demo(Path(args.out) if args.out else None)
            return 0
        if args.command == "run":
            from stewart_hil.rig.run import RunOptions, run_rig

            return run_rig(
                RunOptions(
                    trajectory=args.trajectory,
                    outer_loop=args.outer_loop,
                    duration_s=args.duration,
                    clock=args.clock,
                    rate_hz=args.rate,
                    config=args.config,
                    scenario=args.scenario,
                    faults=args.faults,
                    out=args.out,
                    plots=not args.no_plots,
                    can=args.can,
                    drives=args.drives,
                    configure_only=args.configure_only,
                )
            )
        if args.command == "drives":
            from stewart_hil.rig.drives import run_drives

            return run_drives(args)
        if args.command == "faults":
            from stewart_hil.experiments.faults import main as faults_main

            if args.repeat < 1 or (args.repeat > 1 and args.write_docs):
                print("stewart-hil faults: error: --repeat must be >= 1, and 1 with --write-docs")
                return 2
            return faults_main(args.cases, args.out, args.write_docs, args.repeat)
        if args.command == "soak":
            from stewart_hil.experiments.soak import main as soak_main

            return soak_main(args.duration, args.out, args.clock)
        if args.command == "report":
            from stewart_hil.logs.report import report, summary_text

            print(summary_text(report(args.log, args.out)))
            if args.animate:
                from stewart_hil.logs.animate import animate

                print(f"animation: {animate(args.log, args.out or args.log.parent, args.seconds)}")
            return 0
        if args.command == "export":
            from stewart_hil.logs.report import export

            if not args.csv_dir and not args.candump and not args.mcap:
                print(
                    "stewart-hil export: error: give --csv-dir DIR, --candump FILE and/or "
                    "--mcap FILE",
                    file=sys.stderr,
                )
                return 2
            if args.csv_dir or args.candump:
                for line in export(args.log, args.csv_dir, args.candump, args.can):
                    print(line)
            if args.mcap:
                from stewart_hil.logs.mcap_export import export_mcap

                n = export_mcap(args.log, args.mcap)
                per = ", ".join(f"{t} {k}" for t, k in n.messages.items())
                print(f"{args.mcap}: {sum(n.messages.values())} messages ({per})")
                for ch, k in n.skipped_channels.items():
                    print(f"{args.mcap}: skipped {k} events of {ch}")
            return 0
        if args.command == "test":
            from stewart_hil.commands.test import run_tests

            presets = args.preset or (["default"] if args.quick else ["default", "asan"])
            if args.no_hil and os.environ.get("CI") == "true":
                print("stewart-hil: error: --no-hil is refused in CI", file=sys.stderr)
                return 2
            return run_tests(
                presets, lint=not args.no_lint, pytest_args=args.pytest_args, hil=not args.no_hil
            )
        if args.command == "vm":
            from stewart_hil.rig.vm import run_in_vm

            cmd = args.cmd[1:] if args.cmd[:1] == ["--"] else args.cmd
            if not cmd:
                print("stewart-hil vm: error: missing CMD (stewart-hil vm -- CMD)", file=sys.stderr)
                return 2
            rw = [Path(d).resolve() for d in args.rwdir] or [RESULTS_DIR]
            return run_in_vm(cmd, rwdirs=rw, kvm=args.kvm)
        if args.command == "vcan":
            from stewart_hil.rig.vcan import vcan_down, vcan_up

            if args.action == "up":
                print(vcan_up(args.can, fd=args.fd))
            else:
                print(vcan_down(args.can))
            return 0
        if args.command == "sweep":
            from stewart_hil.experiments.sweep import run_sweep

            return run_sweep(
                args.param,
                args.range,
                args.samples,
                args.seed,
                args.jobs,
                args.cluster,
                Path(args.out) if args.out else None,
            )
        if args.command == "budget":
            from stewart_hil.experiments.budget import run_budget

            return run_budget(args.outer_loop, args.rate)
        if args.command == "paper":
            from stewart_hil.experiments.paper import run_paper

            run_paper(Path(args.out) if args.out else None)
            return 0
        if args.command == "busload":
            from stewart_hil.experiments.busload import run_busload

            return run_busload(args)
        if args.command == "bench":
            from stewart_hil.experiments.bench import run_bench

            return run_bench(args.repetitions)
        if args.command == "timing-stats":
            from stewart_hil.experiments.timing import K_P99, false_alarm_report, load_points

            print(false_alarm_report(load_points(args.dirs), args.k or K_P99))
            return 0
        if args.command == "timing":
            from stewart_hil.experiments.timing_run import run_timing

            try:
                rates = [float(r) for r in args.rates.split(",") if r.strip()]
            except ValueError:
                print(
                    f"stewart-hil timing: error: --rates {args.rates!r}: give rates in Hz",
                    file=sys.stderr,
                )
                return 2
            if not rates or min(rates) <= 0:
                print(
                    "stewart-hil timing: error: --rates needs at least one rate > 0",
                    file=sys.stderr,
                )
                return 2
            return run_timing(
                rates,
                args.load,
                args.fd,
                args.duration,
                args.out,
                args.repeat,
                args.stall_every,
                args.baseline,
            )
        if args.command == "bench-can2lcm":
            from stewart_hil.experiments.can2lcm_bench import run_bench_can2lcm

            return run_bench_can2lcm(args.out)
        if args.command == "model":
            cmd = [str(binary("stewart-model")), *args.args]
            os.execv(cmd[0], cmd)
    except (
        MissingBinaryError,
        ModelCommandError,
        BuildError,
        VmError,
        VcanError,
        NetnsError,
        RigError,
        LogError,
        SweepError,
        BudgetError,
        DrivesError,
        InterfaceError,
        MissingDependencyError,
    ) as e:
        print(f"stewart-hil: error: {e}", file=sys.stderr)
        return 2
    except subprocess.TimeoutExpired as e:
        print(f"stewart-hil: error: {e.cmd[0]} timed out after {e.timeout} s", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        return 130
    return 0


if __name__ == "__main__":
    sys.exit(main())
