"""Command line: parses, sets up logging, calls one library function, maps errors to one line."""

from __future__ import annotations

import logging
import sys
from collections.abc import Callable
from pathlib import Path

import click

from stiffcli import __version__
from stiffcli.errors import StiffcliError

log = logging.getLogger("stiffcli")

_BIG_LOG_BYTES = 20_000_000  # a progress bar for logs larger than this (on a terminal)


def _fail(err: StiffcliError) -> None:
    click.echo(f"Error: {err}", err=True)
    sys.exit(1)


def _pairs(value: str | None, what: str, param: str, example: str) -> tuple[tuple[float, float], ...] | None:
    if value is None:
        return None
    try:
        pairs = []
        for item in value.split(","):
            a, b = item.split(":")
            pairs.append((float(a), float(b)))
        return tuple(pairs)
    except ValueError:
        raise click.BadParameter(f"expected {what} pairs like {example!r}, got {value!r}", param_hint=param) from None


def _triple(value: str | None, what: str, param: str) -> tuple[float, float, float] | None:
    if value is None:
        return None
    try:
        a, b, c = (float(v) for v in value.split(","))
    except ValueError:
        raise click.BadParameter(f"expected {what}, got {value!r}", param_hint=param) from None
    return a, b, c


def _signal_overrides(items: tuple[str, ...]) -> dict[str, str]:
    out: dict[str, str] = {}
    for item in items:
        name, sep, path = item.partition("=")
        if not sep or not name.strip() or not path.strip():
            raise click.BadParameter(f"expected NAME=COLUMN, got {item!r}", param_hint="--signal")
        out[name.strip()] = path.strip()
    return out


def _setup_logging(quiet: bool, verbose: int) -> None:
    level = logging.ERROR if quiet else (logging.DEBUG if verbose > 1 else logging.INFO if verbose else logging.WARNING)
    logging.basicConfig(level=level, format="%(message)s", stream=sys.stderr, force=True)


def _axes_option(_ctx: click.Context, _param: click.Parameter, value: str | None) -> str | None:
    if value is None:
        return None
    from stiffcli.config import LogOptions

    try:
        axes = LogOptions(axis=value).axes
    except StiffcliError as err:
        raise click.BadParameter(str(err).removeprefix("[log] axis "), param_hint="--axis") from None
    return ",".join(axes)


def _reading_options(command: Callable[..., None]) -> Callable[..., None]:
    """--signal, --axis, --time and --resample: how a log is read (estimate, compare)."""
    options = [
        click.option(
            "--signal",
            "signals",
            multiple=True,
            metavar="NAME=PATH",
            help="Map a signal to a topic field or CSV column, e.g. force=/ft_sensor/wrench.wrench.force.z or "
            "force=Fz (repeatable, wins over the config).",
        ),
        click.option(
            "--axis",
            callback=_axes_option,
            metavar="AXIS[,AXIS...]",
            help="Task axis x, y or z (default z), or several such as x,y,z: each is estimated, from one "
            "reading of the log.",
        ),
        click.option(
            "--time",
            "time_source",
            type=click.Choice(["auto", "header", "log"]),
            help="Time stamps of message logs: header stamps, log times, or header when present (default).",
        ),
        click.option(
            "--resample/--no-resample",
            default=None,
            help="Interpolate a log with gaps or irregular stamps onto a uniform grid at the model's ts.",
        ),
    ]
    for option in reversed(options):
        command = option(command)
    return command


@click.group(context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(__version__, prog_name="stiffcli")
def main() -> None:
    """Estimate contact stiffness from force-control logs, without object-position data.

    \b
    stiffcli simulate run.csv --scenario step --ks 2000 --ksn 1000
    stiffcli estimate run.csv -e coba
    """


@main.command()
@click.argument("logs", nargs=-1, required=True, type=click.Path(path_type=Path))
@click.option(
    "-e",
    "--estimator",
    "estimators",
    multiple=True,
    default=("coba",),
    show_default=True,
    help="Estimator to run (repeatable).",
)
@click.option("--model", "anne_model", type=click.Path(path_type=Path), help="ANNE model file (for -e anne).")
@click.option(
    "-c",
    "--config",
    "config_path",
    type=click.Path(path_type=Path),
    help="TOML config with [model], [coba], [signals] and [log] tables.",
)
@click.option(
    "-o",
    "--output",
    "outdir",
    type=click.Path(path_type=Path),
    help="Output folder (default ./stiffcli-out/<log name>/; with several logs, one folder per log inside).",
)
@_reading_options
@click.option(
    "--online",
    is_flag=True,
    help="Also replay each estimator sample by sample, as a controller would run it: print the time per "
    "sample against the log's period, and check the estimates equal the batch path's.",
)
@click.option("--no-plots", is_flag=True, help="Do not draw stiffness.png.")
@click.option("--force", is_flag=True, help="Overwrite files in a non-empty output folder.")
@click.option("-q", "--quiet", is_flag=True, help="Print errors only.")
@click.option("-v", "--verbose", count=True, help="Say more (repeat for debug output).")
def estimate(
    logs: tuple[Path, ...],
    estimators: tuple[str, ...],
    anne_model: Path | None,
    config_path: Path | None,
    outdir: Path | None,
    signals: tuple[str, ...],
    axis: str | None,
    time_source: str | None,
    resample: bool | None,
    online: bool,
    no_plots: bool,
    force: bool,
    quiet: bool,
    verbose: int,
) -> None:
    """Estimate the stiffness over each LOG (CSV, MCAP, ROS 1 bag or ROS 2 bag) and write
    estimates.csv, summary.json and stiffness.png."""
    _setup_logging(quiet, verbose)
    overrides = _signal_overrides(signals)
    from stiffcli.io.atomic import check_output_dir
    from stiffcli.pipeline import estimate_log, write_estimate_outputs

    names = [p.stem if p.suffix else p.name for p in logs]
    if len(set(names)) != len(names):
        _fail(StiffcliError("two logs share a name; estimate them in separate runs with -o"))
    if outdir is None:
        targets = [Path("stiffcli-out") / n for n in names]
    elif len(logs) == 1:
        targets = [outdir]
    else:
        targets = [outdir / n for n in names]
    try:
        for target in targets:
            check_output_dir(target, force=force)
        results = []
        big = sum(p.stat().st_size for p in logs if p.is_file()) > _BIG_LOG_BYTES
        show_bar = sys.stderr.isatty() and not quiet and (len(logs) > 1 or big)
        with click.progressbar(length=2 * len(logs), label="estimating", file=sys.stderr, hidden=not show_bar) as bar:
            for path in logs:
                bar.label = f"estimating {path.name}"
                results.append(
                    estimate_log(
                        path,
                        estimators=estimators,
                        config_path=config_path,
                        signal_overrides=overrides,
                        axis=axis,
                        time_source=time_source,
                        resample=resample,
                        anne_model=anne_model,
                        online=online,
                    )
                )
                bar.update(1)
            for result, target in zip(results, targets, strict=True):
                bar.label = f"writing {target}"
                write_estimate_outputs(result, target, plots=not no_plots, force=force)
                bar.update(1)
    except StiffcliError as err:
        _fail(err)
    if quiet:
        return
    for result, target in zip(results, targets, strict=False):
        s = result.summary
        click.echo(
            f"{result.log.path.name}: {s['samples']} samples at {s['time']['rate_hz']:.4g} Hz, "
            f"{s['duration_s']:.3g} s, "
            + (
                f"axes {', '.join(r.axis for r in result.axes)}"
                if len(result.axes) > 1
                else f"{len(result.episodes)} contact episode(s)"
            )
        )
        for note in result.log.notes:
            click.echo(f"  note: {note}") if not note.startswith("model parameters") else log.info("  note: %s", note)
        for name, source in result.log.sources.items():
            log.info("  %-17s <- %s", name, source)
        if result.time.jittered:
            click.echo(
                f"  note: {result.time.jittered} period(s) off the nominal ts by more than 1 % "
                f"(largest {result.time.max_jitter:.3g} s); tolerated"
            )
        per_axis = s["axes"] if "axes" in s else {"": s}
        for ax, entry in per_axis.items():
            for name, est in entry["estimators"].items():
                parts = [f"final {_nm(est['final'])}", f"median in contact {_nm(est['median_in_contact'])}"]
                if "within_5_percent_from_s" in est:
                    w = est["within_5_percent_from_s"]
                    parts.append("within 5 % of the truth from " + (f"{w:.4g} s" if w is not None else "never"))
                label = f"{ax} {name}" if ax else name
                click.echo(f"  {label:<5} " + " · ".join(parts))
        period = result.config.model.ts
        for axis_result in result.axes:
            for name, rep in axis_result.online.items():
                label = f"{axis_result.axis} {name}" if len(result.axes) > 1 else name
                same = "equals" if rep.max_difference <= 1e-9 else "DIFFERS from"
                click.echo(
                    f"  {label:<5} online: {rep.seconds_per_sample * 1e6:.3g} µs a sample on average, "
                    f"{rep.max_seconds * 1e6:.3g} µs at most (the period is {period * 1e6:.4g} µs); "
                    f"{same} the batch path (largest difference {rep.max_difference:.2g} relative)"
                )
        click.echo(f"  wrote {target}/")


def _nm(value: float | None) -> str:
    return "n/a" if value is None else f"{value:.1f} N/m"


@main.command()
@click.argument("out", type=click.Path(path_type=Path))
@click.option(
    "--scenario",
    type=click.Choice(["step", "sine", "teleop", "contact", "hetero"]),
    default="step",
    show_default=True,
    help="What to simulate (thesis ch. 6).",
)
@click.option(
    "--suite",
    type=click.Choice(["anne-train"]),
    help="Write a suite of runs into the folder OUT instead: anne-train = the ANNE training set of Table 6.4 "
    "and a test set. Only --noise-std, --seed, --force and -c apply.",
)
@click.option("--ks", type=float, help="True stiffness K_s [N/m].")
@click.option("--ksn", type=float, help="Nominal stiffness K_sn of the controller [N/m].")
@click.option("--duration", type=float, help="Length of the run [s].")
@click.option(
    "--noise-std",
    type=float,
    default=0.0,
    show_default=True,
    help="Force-sensor noise std [N] (the thesis's JR3: 0.04).",
)
@click.option("--seed", type=int, default=0, show_default=True, help="Random seed.")
@click.option("--steps", metavar="T:F,...", help="Input force steps, e.g. '0.2:-5,1.8:-10' [s:N].")
@click.option(
    "--schedule",
    metavar="T:K,...",
    help="Piecewise true stiffness instead of --ks, e.g. '0:3000,1.8:300' [s:N/m] (not for contact).",
)
@click.option("--sine", metavar="AMP,FREQ,OFFSET", help="Sine input force [N, Hz, N] (default 2.5,0.5,-2.5).")
@click.option("--teleop", metavar="MEAN,STD,BW", help="Teleoperation-like input [N, N, Hz] (default -4,1.5,2).")
@click.option("--surface-gap", type=float, help="contact: start this far above the surface [m].")
@click.option("--bias", type=float, default=0.0, show_default=True, help="Force-sensor bias [N].")
@click.option("--bias-after-contact", type=float, help="Bias after the first contact [N] (sec. 7.3.3).")
@click.option("--disturbance", metavar="KIND:LEVEL", help="Additional input disturbance: constant:L or two_level:L.")
@click.option("-c", "--config", "config_path", type=click.Path(path_type=Path), help="TOML with a [model] table.")
@click.option(
    "--format",
    "fmt",
    type=click.Choice(["csv", "mcap", "bag", "rosbag2"]),
    default="csv",
    show_default=True,
    help="CSV, MCAP (ROS 2), ROS 1 bag or ROS 2 bag folder.",
)
@click.option(
    "--storage",
    type=click.Choice(["sqlite3", "mcap"]),
    default="sqlite3",
    show_default=True,
    help="Storage of a ROS 2 bag.",
)
@click.option(
    "--axis",
    type=click.Choice(["x", "y", "z"]),
    default="z",
    show_default=True,
    help="Axis of the wrench and pose that carries the simulated axis.",
)
@click.option(
    "--adapt",
    type=click.Choice(["coba", "coba-window", "asba", "anne"]),
    help="Adapt K_sn online from this estimator's estimate (sec. 3.2.3); see docs/simulation.md.",
)
@click.option("--adapt-period", type=float, default=0.012, show_default=True, help="Time between K_sn updates [s].")
@click.option(
    "--adapt-gain",
    type=float,
    default=1.0,
    show_default=True,
    help="Fraction of the way to the estimate K_sn moves per update (first-order filter), in (0, 1].",
)
@click.option(
    "--adapt-deadband",
    type=float,
    default=0.02,
    show_default=True,
    help="Relative change of K_sn below which the controller is not retuned.",
)
@click.option("--model", "anne_model", type=click.Path(path_type=Path), help="ANNE model file (for --adapt anne).")
@click.option("--force", is_flag=True, help="Overwrite OUT and its sidecar (with --suite: replace the suite in OUT).")
def simulate(
    out: Path,
    scenario: str,
    suite: str | None,
    ks: float | None,
    ksn: float | None,
    duration: float | None,
    noise_std: float,
    seed: int,
    steps: str | None,
    schedule: str | None,
    sine: str | None,
    teleop: str | None,
    surface_gap: float | None,
    bias: float,
    bias_after_contact: float | None,
    disturbance: str | None,
    config_path: Path | None,
    fmt: str,
    storage: str,
    axis: str,
    adapt: str | None,
    adapt_period: float,
    adapt_gain: float,
    adapt_deadband: float,
    anne_model: Path | None,
    force: bool,
) -> None:
    """Simulate the thesis force-control loop and write the log OUT with its model parameters
    (a sidecar OUT.toml, or a metadata record in an MCAP file); with --suite, write a suite of
    logs into the folder OUT."""
    if anne_model is not None and adapt != "anne":
        raise click.UsageError("--model is for --adapt anne")
    if suite is not None:
        _simulate_suite(suite, out, noise_std=noise_std, seed=seed, config_path=config_path, force=force)
        return
    from dataclasses import replace

    from stiffcli.config import config_from_tables, load_toml
    from stiffcli.pipeline import adapting_estimator, simulate_to_file
    from stiffcli.sim import Disturbance, ScenarioOptions, build_scenario

    dist = Disturbance()
    if disturbance is not None:
        kind, sep, level = disturbance.partition(":")
        try:
            dist = Disturbance(kind=kind, level=float(level)) if sep else Disturbance(kind="x")
        except (ValueError, StiffcliError):
            raise click.BadParameter(
                f"expected constant:LEVEL or two_level:LEVEL, got {disturbance!r}", param_hint="--disturbance"
            ) from None
    try:
        model = None
        tables: dict = {}
        if config_path is not None:
            tables = load_toml(config_path)
            model = config_from_tables({"model": tables.get("model", {})}).model
            if ksn is None and "nominal_stiffness" in tables.get("model", {}):
                ksn = model.nominal_stiffness  # the config's K_sn unless --ksn says otherwise
        options = ScenarioOptions(
            ks=ks,
            ksn=ksn,
            duration=duration,
            noise_std=noise_std,
            seed=seed,
            steps=_pairs(steps, "TIME:FORCE", "--steps", "0.2:-5,1.8:-10"),
            schedule=_pairs(schedule, "TIME:STIFFNESS", "--schedule", "0:3000,1.8:300"),
            sine=_triple(sine, "AMP,FREQ,OFFSET", "--sine"),
            teleop=_triple(teleop, "MEAN,STD,BANDWIDTH", "--teleop"),
            surface_gap=surface_gap,
            bias=bias,
            bias_after_contact=bias_after_contact,
            disturbance=dist,
        )
        sim_config = build_scenario(scenario, options, model)
        estimator = None
        if adapt is not None:
            est_tables = {k: v for k, v in tables.items() if k not in ("signals", "log", "simulate")}
            est_config = replace(config_from_tables(est_tables), model=sim_config.model)
            if anne_model is not None:
                est_config = replace(est_config, anne=replace(est_config.anne, model=str(anne_model)))
            rule, estimator = adapting_estimator(
                adapt, est_config, period=adapt_period, gain=adapt_gain, deadband=adapt_deadband
            )
            sim_config = replace(sim_config, adapt=rule)
        result = simulate_to_file(
            sim_config, out, scenario=scenario, force=force, fmt=fmt, storage=storage, axis=axis, estimator=estimator
        )
    except StiffcliError as err:
        _fail(err)
    from stiffcli.io import sidecar_path

    n = result.t.shape[0]
    where = "in its metadata" if fmt == "mcap" else f"in {sidecar_path(out).name}"
    ksn_run = result.signals["nominal_stiffness"]
    adapted = f", adapted by {adapt}: K_sn {ksn_run[0]:g} -> {ksn_run[-1]:.6g} N/m" if adapt else ""
    click.echo(
        f"wrote {out} ({n} samples, {result.t[-1]:.3g} s, K_sn = {sim_config.model.nominal_stiffness:g} N/m{adapted}) "
        f"and its model parameters {where}"
    )


_SUITE_OPTIONS = ("out", "suite", "noise_std", "seed", "config_path", "force")  # what --suite takes


def _simulate_suite(
    suite: str, out: Path, *, noise_std: float, seed: int, config_path: Path | None, force: bool
) -> None:
    """simulate --suite: refuse the single-run options, then write the suite into the folder OUT."""
    from click.core import ParameterSource

    ctx = click.get_current_context()
    given = [
        max(param.opts, key=len)
        for param in ctx.command.params
        if param.name not in _SUITE_OPTIONS
        and ctx.get_parameter_source(param.name or "") not in (None, ParameterSource.DEFAULT)
    ]
    if given:
        raise click.UsageError(
            f"{', '.join(given)} {'does' if len(given) == 1 else 'do'} not apply to --suite, which makes its own "
            "runs; only --noise-std, --seed, --force and -c do"
        )
    from stiffcli.config import config_from_tables, load_toml
    from stiffcli.sim import write_anne_suite

    try:
        model = None
        if config_path is not None:
            model = config_from_tables({"model": load_toml(config_path).get("model", {})}).model
        result = write_anne_suite(out, noise_std=noise_std, seed=seed, model=model, force=force)
    except StiffcliError as err:
        _fail(err)
    click.echo(
        f"wrote {len(result.train)} training and {len(result.test)} test runs of {suite} "
        f"({result.samples_per_run} samples each) into {out}/ (train/, test/, suite.json)"
    )


@main.command()
@click.argument("logs", nargs=-1, required=True, type=click.Path(path_type=Path), metavar="LOG_OR_DIR...")
@click.option(
    "-e",
    "--estimator",
    "estimators",
    multiple=True,
    default=("coba",),
    show_default=True,
    help="Estimator to compare (repeatable).",
)
@click.option("--baseline", help="Position-based baseline to compare with: rls or rls-joint (needs position).")
@click.option("--model", "anne_model", type=click.Path(path_type=Path), help="ANNE model file (for -e anne).")
@click.option("-c", "--config", "config_path", type=click.Path(path_type=Path), help="TOML config for every log.")
@click.option(
    "-o",
    "--output",
    "outdir",
    type=click.Path(path_type=Path),
    default=Path("stiffcli-compare"),
    show_default=True,
    help="Output folder.",
)
@click.option("--jobs", type=int, default=1, show_default=True, help="Logs estimated in parallel.")
@_reading_options
@click.option("--skip-bad", is_flag=True, help="Leave out logs that cannot be read, and list them in the report.")
@click.option("--no-plots", is_flag=True, help="Metrics only, no pictures.")
@click.option("--force", is_flag=True, help="Overwrite files in a non-empty output folder.")
@click.option("-q", "--quiet", is_flag=True, help="Print errors only.")
def compare(
    logs: tuple[Path, ...],
    estimators: tuple[str, ...],
    baseline: str | None,
    anne_model: Path | None,
    config_path: Path | None,
    outdir: Path,
    jobs: int,
    signals: tuple[str, ...],
    axis: str | None,
    time_source: str | None,
    resample: bool | None,
    skip_bad: bool,
    no_plots: bool,
    force: bool,
    quiet: bool,
) -> None:
    """Run every estimator and a baseline on every log (a folder stands for the logs in it) and write
    metrics.csv, summary.json, pictures, report.html and report.md."""
    from stiffcli.io.atomic import check_output_dir
    from stiffcli.report.compare import compare_logs, find_logs, write_comparison

    overrides = _signal_overrides(signals)
    options = {
        "config_path": config_path,
        "signal_overrides": overrides,
        "axis": axis,
        "time_source": time_source,
        "resample": resample,
        "anne_model": anne_model,
    }
    try:
        check_output_dir(outdir, force=force)
        n_logs = len(find_logs(logs))
        show_bar = sys.stderr.isatty() and not quiet
        with click.progressbar(length=n_logs, label="comparing", file=sys.stderr, hidden=not show_bar) as bar:
            comparison = compare_logs(
                logs,
                estimators=estimators,
                baseline=baseline,
                options=options,
                jobs=jobs,
                skip_bad=skip_bad,
                progress=lambda _label: bar.update(1),
            )
        written = write_comparison(comparison, outdir, force=force, plots=not no_plots)
    except StiffcliError as err:
        _fail(err)
    if quiet:
        return
    for lc in comparison.logs:
        parts = []
        for name in comparison.estimators:
            if name in lc.unavailable:
                parts.append(f"{name} n/a")
                continue
            m = lc.metrics[name]
            med = m.get("episode_medians") or []
            text = ", ".join("–" if v is None else f"{v:.0f}" for v in med)
            parts.append(f"{name} {text} N/m" if med else f"{name} no contact")
        click.echo(f"{lc.label}: " + " · ".join(parts))
    for path, why in comparison.skipped.items():
        click.echo(f"left out {path}: {why}")
    click.echo(
        f"wrote {outdir}/ ({', '.join(w for w in written if not w.endswith('.png'))} and "
        f"{sum(w.endswith('.png') for w in written)} picture(s))"
    )


@main.command("train-anne")
@click.argument("runs", nargs=-1, required=True, type=click.Path(path_type=Path), metavar="RUN_OR_DIR...")
@click.option("-o", "--output", "out", type=click.Path(path_type=Path), required=True, help="Model file to write.")
@click.option(
    "--labels",
    type=click.Choice(["truth", "coba"]),
    default="truth",
    show_default=True,
    help="Train on the runs' stiffness signal, or on COBA's estimate where the truth is unknown.",
)
@click.option("--hidden", type=int, default=10, show_default=True, help="Hidden neurons per network.")
@click.option("--samples-per-run", type=int, default=400, show_default=True, help="Random instants taken per run.")
@click.option(
    "--representation",
    type=click.Choice(["diff", "thesis"]),
    default="diff",
    show_default=True,
    help="Network input: force differences, or the raw window of thesis eq. 5.4.",
)
@click.option("--lags", type=int, default=9, show_default=True, help="Force and command terms in the window.")
@click.option(
    "--stride",
    type=int,
    default=1,
    show_default=True,
    help="Samples per force change and command average (diff); 30 with --lags 8 copes with sensor noise.",
)
@click.option("--max-epochs", type=int, default=300, show_default=True, help="L-BFGS epochs at most per network.")
@click.option("--seed", type=int, default=0, show_default=True, help="Random seed (training is deterministic).")
@click.option("-c", "--config", "config_path", type=click.Path(path_type=Path), help="TOML config for the runs.")
@click.option("--force", is_flag=True, help="Overwrite the model file.")
@click.option("-q", "--quiet", is_flag=True, help="Print errors only.")
def train_anne_command(
    runs: tuple[Path, ...],
    out: Path,
    labels: str,
    hidden: int,
    samples_per_run: int,
    representation: str,
    lags: int,
    stride: int,
    max_epochs: int,
    seed: int,
    config_path: Path | None,
    force: bool,
    quiet: bool,
) -> None:
    """Train ANNE's network bank from labelled runs (one network per nominal stiffness) into the -o file."""
    from stiffcli.anne import TrainOptions, train_anne

    def progress(k_t: float, epoch: int, val_rmse: float) -> None:
        if not quiet and sys.stderr.isatty():
            click.echo(
                f"\r  K_T = {k_t:6g} N/m  epoch {epoch:4d}  validation RMSE {val_rmse:8.1f} N/m", nl=False, err=True
            )

    try:
        options = TrainOptions(
            labels=labels,
            hidden=hidden,
            samples_per_run=samples_per_run,
            seed=seed,
            lags_y=lags,
            lags_u=lags,
            representation=representation,
            stride=stride,
            max_epochs=max_epochs,
        )
        model, report = train_anne(runs, out, options, config_path=config_path, force=force, progress=progress)
    except StiffcliError as err:
        _fail(err)
    if not quiet and sys.stderr.isatty():
        click.echo("", err=True)
    if quiet:
        return
    for net in model.networks:
        k = net.k_t
        click.echo(
            f"ANN{k:g}: {report.runs.get(k, 0)} runs, {report.samples.get(k, 0)} samples, "
            f"{report.epochs.get(k, 0)} epochs, RMSE {net.train_rmse:.1f} N/m training, "
            f"{net.val_rmse:.1f} N/m validation"
        )
    for note in report.notes:
        click.echo(f"note: {note}")
    click.echo(f"wrote {out} (K_s seen in training {model.k_s_range[0]:g} to {model.k_s_range[1]:g} N/m)")


@main.command()
@click.argument("log_path", metavar="LOG", type=click.Path(path_type=Path))
@click.option("--json", "as_json", is_flag=True, help="Print JSON for scripts.")
@click.option("--signal", "signals", multiple=True, metavar="NAME=PATH", help="Signal map entries to try.")
@click.option("-c", "--config", "config_path", type=click.Path(path_type=Path), help="TOML config ([signals], [log]).")
@click.option("--axis", type=click.Choice(["x", "y", "z"]), help="Axis for automatic mapping (default z).")
def inspect(
    log_path: Path, as_json: bool, signals: tuple[str, ...], config_path: Path | None, axis: str | None
) -> None:
    """Show what LOG holds: topics, types, rates, numeric fields and the signal map stiffcli would use."""
    import json

    from stiffcli.pipeline import inspect_log

    try:
        info = inspect_log(log_path, signal_overrides=_signal_overrides(signals), config_path=config_path, axis=axis)
    except StiffcliError as err:
        _fail(err)
    if as_json:
        click.echo(json.dumps(info, indent=2))
        return
    click.echo(_inspect_text(info))


def _inspect_text(info: dict) -> str:
    lines = []
    if info["format"] == "csv":
        rate = f"{info['rate_hz']:.4g} Hz" if info["rate_hz"] else "unknown rate"
        lines.append(f"{info['log']}: CSV, {info['samples']} samples at {rate}, {info['duration_s']:.4g} s")
        lines.append(f"time: {info['time_source']}")
        lines.append("columns: " + ", ".join(info["columns"]))
        if info.get("comment_lines"):
            lines.append(f"comments: {info['comment_lines']} line(s) before the header, skipped")
    else:
        lines.append(
            f"{info['log']}: {info['format']}, {len(info['topics'])} topics, {info['messages']} messages, "
            f"{info['duration_s']:.4g} s" + (", model parameters in metadata" if info["metadata"] else "")
        )
        width = max([len(t["topic"]) for t in info["topics"]] + [5])
        twidth = max([len(t["type"]) for t in info["topics"]] + [4])
        lines.append(f"  {'topic':<{width}}  {'type':<{twidth}}  {'count':>7}  {'rate':>10}  stamps")
        for t in info["topics"]:
            rate = f"{t['rate_hz']:.4g} Hz" if t["rate_hz"] else "-"
            lines.append(f"  {t['topic']:<{width}}  {t['type']:<{twidth}}  {t['count']:>7}  {rate:>10}  {t['stamps']}")
        lines.append("numeric fields (paste into --signal NAME=PATH or [signals]):")
        for t in info["topics"]:
            for f in t["numeric_fields"]:
                lines.append(f"  {f}")
    if info.get("sidecar"):
        lines.append(f"model parameters: {info['sidecar']}")
    lines.append("signal map stiffcli would use:")
    for name, path in info["signal_map"].items():
        lines.append(f"  {name:<17} = {path}")
    if info.get("problem"):
        lines.append(f"  problem: {info['problem']}")
    if info.get("missing"):
        lines.append("  not in the log: " + ", ".join(info["missing"]))
    if info["signal_map"]:
        lines.append("as a config:\n  [signals]")
        lines.extend(f'  {k} = "{v}"' for k, v in info["signal_map"].items())
    return "\n".join(lines)


if __name__ == "__main__":
    main()
