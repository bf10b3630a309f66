"""The ``sbamp-twin`` command line.

Each command is a thin shell over a library function; user mistakes (a missing file, an
unknown track, a malformed scenario, an output directory that cannot be one) print one
line naming the problem and exit with code 2, never a traceback. Ctrl-C and SIGTERM stop
cleanly (recordings closed, the part that ran written) with code 130 or 143.
"""

from __future__ import annotations

import json
import logging
import os
import sys
from pathlib import Path
from typing import Annotated

import typer
import yaml
from rich.console import Console
from rich.markup import escape

from sbamp_twin.builtin_scenarios import list_scenarios, resolve_scenario, scenarios_dir
from sbamp_twin.errors import RecordingError, UserInputError
from sbamp_twin.hardware import run_hardware
from sbamp_twin.interrupts import exit_code, sigterm_as_interrupt
from sbamp_twin.metrics_report import metrics_schema
from sbamp_twin.outputs import check_out_dir
from sbamp_twin.scenario import load_scenario, scenario_schema
from sbamp_twin.sim.car_profile import load_profile

# The machinery of each command (MuJoCo, numba, matplotlib, the ROS 2 client, the
# viewer) is imported inside the command, marked "lazy": `sbamp-twin --help` and a
# one-line user error then answer without loading any of it. What is imported above is
# what the package root loads anyway (the typed scenario tree) or costs nothing.

# Nothing needs a window; make MuJoCo/GLFW headless before anything imports them.
os.environ.setdefault("MUJOCO_GL", "egl")
os.environ.setdefault("PYOPENGL_PLATFORM", "egl")

app = typer.Typer(
    name="sbamp-twin",
    help="A MuJoCo digital twin of an F1/10 car running SBAMP (RRT* + online SEDS).",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
)
console = Console(stderr=True)

ScenarioArg = Annotated[Path, typer.Argument(
    help="A scenario YAML file, or the name of a built-in one (`sbamp-twin scenarios` "
         "lists them).")]
PolicyHelp = ("An outside controller as the arm: module:function or file.py:function, "
              "called with each observation, returning (steering_angle, speed); "
              "see docs/environments.md.")


def _policy_changes(policy: str | None) -> dict[str, str]:
    """Scenario changes for ``--policy`` (checked here, so a typo fails before any run)."""
    if policy is None:
        return {}
    # lazy: the policy arm brings the safety layer and numba's kernels
    from sbamp_twin.runtime.policy_arm import load_policy

    load_policy(policy, "--policy")
    return {"arm": "policy", "policy": policy}


@app.command()
def run(
    scenario: ScenarioArg,
    out: Annotated[Path, typer.Option("--out", "-o", help="Output directory.")] = Path("runs/run"),
    arm: Annotated[str | None, typer.Option(help="sbamp | rrt_pure_pursuit | policy")] = None,
    policy: Annotated[str | None, typer.Option(help=PolicyHelp)] = None,
    seed: Annotated[int | None, typer.Option(help="Override the scenario's seed.")] = None,
    duration: Annotated[float | None, typer.Option(help="Override duration_s.")] = None,
    record: Annotated[bool | None, typer.Option(
        "--record/--no-record",
        help="Write both recording.rrd and run.mcap (--record) or neither (--no-record), "
             "whatever the scenario's record: section says. Default: as the file says.",
        show_default=False)] = None,
    hardware: Annotated[bool, typer.Option(
        help="Run the stack on the car (or `sbamp-twin bridge`) over ROS 2 until Ctrl-C "
             "(or --duration s); records OUT/run.mcap unless --no-record.")] = False,
) -> None:
    """Run one scenario offscreen; writes OUT/metrics.json, trajectory.csv and, as recorded,
    recording.rrd / run.mcap. An earlier run in OUT is kept if this one fails."""
    sc = load_scenario(scenario)
    changes: dict[str, object] = {}
    if arm is not None:
        changes["arm"] = arm
    if seed is not None:
        changes["seed"] = seed
    if duration is not None:
        changes["duration_s"] = duration
    changes.update(_policy_changes(policy))
    if changes:
        sc = sc.with_overrides(**changes)
    if hardware or sc.backend == "hardware":
        raise typer.Exit(run_hardware(sc, None if record is False else out,
                                      duration_s=duration))
    check_out_dir(out)

    # lazy: the progress bar (rich.progress, ~30 ms) only for commands that show one
    from rich.progress import (
        BarColumn,
        Progress,
        SpinnerColumn,
        TextColumn,
        TimeElapsedColumn,
        TimeRemainingColumn,
    )

    # lazy: the simulator (MuJoCo, numba's kernels, the recorders)
    from sbamp_twin.runtime.sim_runner import run_scenario

    # The spinner and the elapsed time keep moving while a large world loads.
    with Progress(SpinnerColumn(), TextColumn("[bold]{task.description}"), BarColumn(),
                  TextColumn("{task.completed:.1f}/{task.total:.0f} s sim"),
                  TimeElapsedColumn(), TimeRemainingColumn(), console=console,
                  transient=True) as bar:
        label = f"{sc.name} ({sc.arm})"
        task = bar.add_task(f"{label}: loading", total=sc.duration_s)
        result = run_scenario(
            sc, out, record=record, progress=lambda t: bar.update(task, completed=t),
            stage=lambda what: bar.update(task, description=f"{label}: {what}"))
    m = result.metrics
    console.print(
        f"[green]done[/] {sc.name} ({sc.arm}, seed {sc.seed}): {m['duration_s']:.1f} s sim in "
        f"{m['wall_time_s']:.1f} s ({m['real_time_factor']}x real time), "
        f"collisions {m['collisions']}, progress {m['progress_m']:.1f} m -> {out}",
        highlight=False)


@app.command()
def sweep(
    scenario: ScenarioArg,
    out: Annotated[Path, typer.Option("--out", "-o", help="Output directory.")],
    trials: Annotated[int | None, typer.Option(help="Seeds per condition and arm.")] = None,
    workers: Annotated[int, typer.Option(help="Parallel worker processes.")] = max(
        1, (os.cpu_count() or 2)),
    executor: Annotated[str, typer.Option(help="local | ray")] = "local",
    arm: Annotated[list[str] | None, typer.Option(help="Restrict to these arms.")] = None,
    policy: Annotated[str | None, typer.Option(
        help=PolicyHelp + " Adds the 'policy' arm to the sweep's arms.")] = None,
    record: Annotated[bool, typer.Option(
        help="Record every trial (.rrd and .mcap, large); the scenario's record: section "
             "is ignored in sweeps.")] = False,
) -> None:
    """Run a scenario's sweep (conditions x arms x seeds); writes OUT/summary.json.

    Finished trials are kept: run it again with the same OUT to resume."""
    # lazy: the sweep runs the simulator (MuJoCo, numba) and may start Ray
    from sbamp_twin.sweep import run_sweep

    sc = load_scenario(scenario)
    if policy is not None:
        sc = sc.with_overrides(policy=_policy_changes(policy)["policy"])
        if arm is None:
            arm = [*dict.fromkeys([*sc.sweep.arms, "policy"])]
    check_out_dir(out)
    summary = run_sweep(sc, out, trials=trials, workers=workers, executor=executor,
                        arms=tuple(arm) if arm else None, record=record, console=console)
    console.print(f"[green]done[/] {summary['completed']}/{summary['planned']} trials -> "
                  f"{out / 'summary.json'}", highlight=False)


@app.command()
def report(
    sweep_dir: Annotated[Path, typer.Argument(help="A directory written by `sweep`.")],
) -> None:
    """Write SWEEP_DIR/report.md with tables (mean, 95% CI) and PNG plots."""
    # lazy: matplotlib and scipy's statistics (seconds to import)
    from sbamp_twin.report import write_report

    path = write_report(sweep_dir)
    console.print(f"[green]wrote[/] {path}", highlight=False)


@app.command()
def view(
    run_dir: Annotated[Path, typer.Argument(help="A run directory with recording.rrd.")],
    foxglove: Annotated[bool, typer.Option(
        "--foxglove", help="Instead of opening Rerun, write the Foxglove layout for the "
                           "run's run.mcap next to it and say how to open both.")] = False,
) -> None:
    """Open a run's recording in the Rerun viewer (or set it up for Foxglove)."""
    # lazy: the viewer launcher and the recorders' registry (~30 ms)
    from sbamp_twin.recording.viewer import foxglove_layout, open_viewer

    if foxglove:
        mcap, layout = foxglove_layout(run_dir)
        console.print(f"wrote {layout}\nIn Foxglove: open {mcap}, then Layouts > Import "
                      "from file... and pick that file.", highlight=False, soft_wrap=True)
        return
    raise typer.Exit(open_viewer(run_dir))


@app.command("import-map")
def import_map(
    map_yaml: Annotated[Path, typer.Argument(help="A ROS map_server map .yaml.")],
    out: Annotated[Path, typer.Option("--out", "-o", help="MJCF world to write.")],
    wall_height: Annotated[float, typer.Option(help="Wall height (m), 0.01..10.")] = 0.3,
    min_cells: Annotated[int, typer.Option(
        help="Drop occupied specks of fewer cells than this (fewer boxes: faster runs).")] = 1,
) -> None:
    """Import a ROS map_server map (yaml + pgm/png) into a MuJoCo world.

    Put a centerline CSV (f1tenth_racetracks format) next to the world as NAME.csv and
    scenarios can use the track by name.
    """
    # lazy: the progress bar, as in run
    from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn

    # lazy: the map importer (Pillow, numba's kernels)
    from sbamp_twin.sim.map_import import check_import_options, check_out_xml
    from sbamp_twin.sim.map_import import import_map as do_import

    check_import_options(wall_height, min_cells)
    check_out_xml(out)
    with Progress(TextColumn("[bold]{task.description}"), BarColumn(), TimeElapsedColumn(),
                  console=console, transient=True) as bar:
        task = bar.add_task("importing", total=1.0)
        rep = do_import(map_yaml, out, wall_height=wall_height, min_cells=min_cells,
                        progress=lambda what, f: bar.update(task, description=what,
                                                            completed=f))
    console.print(f"[green]wrote[/] {rep.summary()}", highlight=False)


@app.command()
def replay(
    log: Annotated[Path, typer.Argument(
        help="A ROS 2 log with /scan and odometry: an .mcap file or a rosbag2 directory.")],
    scenario: Annotated[Path, typer.Option(help="The scenario whose stack to replay.")],
    out: Annotated[Path, typer.Option("--out", "-o", help="Output directory.")],
    odom_topic: Annotated[str | None, typer.Option(
        help="Odometry topic (default: the scenario's hardware.odom_topic if the log has "
             "it, else the first of /odom, /pf/pose/odom, /ego_racecar/odom in the log).")]
        = None,
    scan_topic: Annotated[str | None, typer.Option(
        help="LaserScan topic (default: the scenario's hardware.scan_topic if the log has "
             "it, else /scan).")] = None,
) -> None:
    """Feed a recorded /scan + odometry log through the stack; writes commands.csv.

    Messages are replayed in recorded time order on the simulator's tick grid, so an MCAP
    written by `sbamp-twin run` (record.every_n: 1) reproduces that run's commands.
    """
    # lazy: the MCAP reader and the whole stack (numba's kernels)
    from sbamp_twin.runtime.replay import replay_log

    notes: list[str] = []
    res = replay_log(log, load_scenario(scenario), out, odom_topic=odom_topic,
                     scan_topic=scan_topic, notes=notes)
    for note in notes:
        console.print(f"[yellow]warning:[/] {note}", highlight=False)
    console.print(f"[green]replayed[/] {res['commands']} commands -> {out / 'commands.csv'}",
                  highlight=False)


@app.command()
def calibrate(
    log: Annotated[Path | None, typer.Argument(
        help="A ROS 2 log of a drive (an .mcap file or a rosbag2 directory): drive "
             "commands (/ackermann_cmd, /drive or /teleop) and odometry (/odom or "
             "/pf/pose/odom).",
        show_default=False)] = None,
    out: Annotated[Path, typer.Option("--out", "-o", help="The car profile YAML to write.")]
        = Path("car.yaml"),
    base: Annotated[str, typer.Option(
        "--base-profile", help="Profile to start from (name or YAML); unfitted values "
        "are kept from it.")] = "forzaeth_nuc2",
    odom_topic: Annotated[str | None, typer.Option(
        help="Odometry topic (default: the first of /odom, /pf/pose/odom, /ego_racecar/odom).")]
        = None,
    drive_topic: Annotated[str | None, typer.Option(
        help="Drive command topic (default: the first of /ackermann_cmd, ackermann_mux's "
             "output on f1tenth_system, /drive, /teleop).")] = None,
    excitation_csv: Annotated[Path | None, typer.Option(
        help="Write the excitation manoeuvre's commands (t, speed, steering_angle) as CSV "
        "and exit.")] = None,
    record_excitation: Annotated[Path | None, typer.Option(
        help="Drive the twin through the excitation manoeuvre (with --profile) and write "
        "this MCAP, then exit.")] = None,
    profile: Annotated[str, typer.Option(
        help="The twin's car profile for --record-excitation.")] = "forzaeth_nuc2",
) -> None:
    """Fit a car profile (tyres, steering lag, acceleration limits) to a recorded drive."""
    # lazy: the excitation manoeuvre's kinematics (numba)
    from sbamp_twin.sim import excitation

    if excitation_csv is not None:
        excitation.write_csv(excitation_csv)
        console.print(f"[green]wrote[/] {excitation_csv} ({excitation.duration():.0f} s; "
                      "the path spans about 40 x 30 m)", highlight=False)
        return
    if record_excitation is not None:
        # lazy: MuJoCo, only to drive the twin
        from sbamp_twin.sim.world import World, WorldConfig

        world = World(excitation.open_floor_xml(), WorldConfig(profile=profile))
        with console.status("driving the twin through the excitation manoeuvre"):
            excitation.record_twin(world, record_excitation)
        console.print(f"[green]wrote[/] {record_excitation}", highlight=False)
        return
    if log is None:
        raise UserInputError("calibrate: give a LOG to fit, or --excitation-csv / "
                             "--record-excitation")
    # lazy: the fit (scipy's least squares, numba, the rosbags reader)
    from sbamp_twin.sim.calibrate import calibrate as fit_profile
    from sbamp_twin.sim.calibrate import (
        excitation_hint,
        format_fit,
        read_drive_log,
    )

    start = load_profile(base)
    notes: list[str] = []
    data = read_drive_log(log, odom_topic, notes, drive_topic=drive_topic)
    for hint in [*notes, *excitation_hint(data)]:
        console.print(f"[yellow]warning:[/] {hint}", highlight=False)
    with console.status(f"fitting {len(data.t)} odometry samples"):
        fit = fit_profile(data, start, name=out.stem, source=log.name)
    typer.echo(format_fit(fit))
    out.write_text(fit.profile.to_yaml())
    console.print(f"[green]wrote[/] {out}: use it with `world: {{profile: {out}}}` in a "
                  "scenario", highlight=False)


@app.command()
def schema(
    out: Annotated[Path | None, typer.Argument(
        help="Where to write the JSON schema (default: print it).")] = None,
    metrics: Annotated[bool, typer.Option(
        "--metrics", help="The schema of metrics.json instead of scenario files.")] = False,
) -> None:
    """Write the JSON schema of scenario files, for completion and validation in an editor:
    put '# yaml-language-server: $schema=PATH' at the top of a scenario (see README)."""
    text = json.dumps(metrics_schema() if metrics else scenario_schema(), indent=2) + "\n"
    if out is None:
        sys.stdout.write(text)
        return
    try:
        out.write_text(text)
    except OSError as exc:
        raise UserInputError(f"{out}: cannot write the schema ({exc.strerror or exc})") from None
    console.print(f"wrote {out}", highlight=False)


@app.command()
def bridge(
    scenario: ScenarioArg,
    out: Annotated[Path, typer.Option("--out", "-o", help="Output directory.")] = Path(
        "runs/bridge"),
    rate: Annotated[float, typer.Option(
        help="Sim seconds per wall second (1 = real time; > 1 for nodes on use_sim_time, "
             "which follow /clock).")] = 1.0,
    record: Annotated[bool | None, typer.Option(
        "--record/--no-record",
        help="Write both recording.rrd and run.mcap (--record) or neither (--no-record). "
             "Default: as the scenario's record: section says.", show_default=False)] = None,
) -> None:
    """Serve the MuJoCo twin as a ROS 2 car (f1tenth_system / f1tenth_gym_ros topics).

    Publishes /scan, /odom, /pf/pose/odom, /tf, /tf_static, /map, /clock and events;
    drives on /drive (ackermann_msgs/AckermannDriveStamped; 0.2 s without one = zero
    speed). Waits for a node on /drive, runs the scenario, writes OUT/metrics.json and
    the recordings as `run` does. Start the stack with `sbamp-twin run SCENARIO --hardware`.
    """
    # lazy: the ROS 2 client (rclpy, an optional extra) and the simulator
    from sbamp_twin.bridge.run import run_bridge
    from sbamp_twin.ros.rclpy_adapter import require_ros_messages

    if not resolve_scenario(scenario).is_file():
        load_scenario(scenario)  # the "not found" error, before any ROS message
    require_ros_messages()
    sc = load_scenario(scenario)
    m = run_bridge(sc, out, rate=rate, record=record, on_ready=lambda: console.print(
        f"bridge: {sc.name} as a ROS 2 car at {rate:g}x; waiting for a node on the drive "
        "topic", highlight=False))
    b = m["bridge"]
    console.print(
        f"[green]done[/] {sc.name}: {m['duration_s']:.1f} s sim, collisions "
        f"{m['collisions']}, progress {m['progress_m']:.1f} m, drive {b['drive_messages']} "
        f"messages ({b['drive_rate_hz']} Hz) -> {out}", highlight=False)


@app.command("setup-ros")
def setup_ros() -> None:
    """Build ackermann_msgs and tf2_msgs once (cached wheels) and install them.

    Needs the `ros` extra (pip install -e '.[ros]'), cmake and a C/C++ compiler the first
    time (~40 s); later calls install from the cache in ~1 s, offline. On a car with
    /opt/ros/jazzy sourced the system packages are used and this does nothing.
    """
    # lazy: the ROS 2 message build tooling (the optional ros extra)
    from sbamp_twin.ros.build_msgs import ensure_ros_messages

    ensure_ros_messages(log=lambda s: console.print(s, highlight=False))
    console.print("[green]ready[/] ackermann_msgs and tf2_msgs import", highlight=False)


@app.command()
def tracks() -> None:
    """List the built-in tracks."""
    # lazy: the track registry compiles worlds with MuJoCo
    from sbamp_twin.sim.tracks import list_tracks

    for name in list_tracks():
        typer.echo(name)


@app.command()
def scenarios() -> None:
    """List the built-in scenarios (run one by name: `sbamp-twin run straightaway`)."""
    folder = scenarios_dir()
    for name in list_scenarios():
        try:
            data = yaml.safe_load((folder / f"{name}.yaml").read_text(encoding="utf-8"))
        except (OSError, yaml.YAMLError):
            data = None
        about = data.get("description", "") if isinstance(data, dict) else ""
        typer.echo(f"{name:<28} {about}".rstrip())


class _ConsoleLogHandler(logging.Handler):
    """Library warnings (e.g. the cost of a very large map) as one line each on stderr."""

    def emit(self, record: logging.LogRecord) -> None:
        level = record.levelname.lower()
        colour = "yellow" if record.levelno < logging.ERROR else "bold red"
        console.print(f"[{colour}]{level}:[/] {record.getMessage()}", highlight=False,
                      soft_wrap=True)


def _setup_logging() -> None:
    logger = logging.getLogger("sbamp_twin")
    if not any(isinstance(h, _ConsoleLogHandler) for h in logger.handlers):
        logger.addHandler(_ConsoleLogHandler(level=logging.WARNING))
    logger.setLevel(logging.INFO)


def main() -> None:
    _setup_logging()
    try:
        # SIGTERM (kill, docker stop, a scheduler) stops a command like Ctrl-C does.
        with sigterm_as_interrupt():
            # Without standalone mode click returns exit codes (130 for an interrupt, a
            # command's typer.Exit code) and lets our typed errors through to be printed
            # as one line.
            code = app(standalone_mode=False)
    except UserInputError as exc:
        _print_error(str(exc))
        sys.exit(2)
    except KeyboardInterrupt:
        code = 130
    except typer.TyperException as exc:  # usage errors: bad option, missing argument
        show = getattr(exc, "show", None)  # typer's error classes are not exported
        if type(exc).__name__ == "NoArgsIsHelpError" and callable(show):  # `sbamp-twin`
            show()  # alone: the help
            sys.exit(getattr(exc, "exit_code", 2))
        fmt = getattr(exc, "format_message", None)
        message = " ".join((fmt() if callable(fmt) else str(exc)).split())
        ctx = getattr(exc, "ctx", None)
        hint = f" (see '{ctx.command_path} --help')" if ctx is not None else ""
        _print_error(f"{message}{hint}")
        sys.exit(getattr(exc, "exit_code", 2))
    except MemoryError:
        _print_error("out of memory: the run asked for more than this machine has "
                     "(a very large map or grid?)")
        sys.exit(2)
    except OSError as exc:  # the file system refused (disk full, permissions): not a bug
        where = f"{exc.filename}: " if getattr(exc, "filename", None) else ""
        _print_error(f"{where}{exc.strerror or exc}")
        sys.exit(1)
    except RecordingError as exc:  # the same, met by the recording writer process
        _print_error(str(exc))
        sys.exit(1)
    if code == 130:
        code = exit_code()
        console.print("interrupted: recordings were closed; finished work is kept")
    sys.exit(code if isinstance(code, int) else 0)


def _print_error(message: str) -> None:
    # escape: "[ros]" in an install line is not a style tag
    console.print(f"[bold red]error:[/] {escape(message)}", highlight=False, soft_wrap=True)


if __name__ == "__main__":
    main()
