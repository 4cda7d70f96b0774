"""The ``hsiloop`` command line: ``demo``, ``run``, ``crowd``, ``serviceability``, ``check``, ``priors``, ``simulate``, ``frf``.

Bad input of any kind ends with one line on stderr and exit status 2, and
leaves the output folder untouched: every input is checked before the first
file is written.
"""

from __future__ import annotations

import logging
import sys
from pathlib import Path
from typing import TYPE_CHECKING

import click

from . import __version__
from .errors import HsiloopError

if TYPE_CHECKING:  # the commands import the study layer when they run, to keep `hsiloop --help` fast
    from .study.summary_types import RunSummary, StudySummary

__all__ = ["cli", "main"]

_OUT_HELP = (
    "Output folder: new, empty, or holding an earlier hsiloop run (which is replaced, or continued with --resume)."
)


@click.group(context_settings={"help_option_names": ["-h", "--help"], "max_content_width": 100})
@click.version_option(__version__, prog_name="hsiloop")
@click.option("-v", "--verbose", is_flag=True, help="Log what the library does (stderr).")
def cli(verbose: bool) -> None:
    """hsiloop: people standing on a structure, modelled as feedback controllers.

    \b
    Start here:
      hsiloop demo                          the thesis end to end on simulated records (~3 min)
      hsiloop run examples/configuration_a.toml --out results
    A study file (TOML) describes the records, the models, their priors and the
    settings; examples/configuration_a.toml documents every key.
    """
    logging.basicConfig(
        level=logging.INFO if verbose else logging.WARNING, format="%(levelname)s %(name)s: %(message)s"
    )
    # Warnings are in the report; keep the progress bar clean unless asked (set both ways: main() may run twice).
    logging.getLogger("hsiloop").setLevel(logging.INFO if verbose else logging.ERROR)


def _finish(summary: RunSummary, out: str) -> None:
    from .demo import demo_text

    click.echo(demo_text(summary))
    report = Path(out) / "report.html"
    click.echo(f"\nReport: {report.resolve()}\nNumbers: {(Path(out) / 'summary.json').resolve()}")


def _run_options(what: str, *, workers_help: str = ".  [default: the number of cores, at most 4]"):
    """--resume, --quiet and -j/--workers, shared by the commands that run stages."""

    def decorate(command):
        for option in reversed(
            (
                click.option(
                    "--resume", is_flag=True, help=f"Continue an interrupted {what} from its last completed stage."
                ),
                click.option("--quiet", is_flag=True, help="No progress bar."),
                click.option(
                    "-j",
                    "--workers",
                    type=click.IntRange(min=1),
                    default=None,
                    help="Stages run at a time, each in its own process" + workers_help,
                ),
            )
        ):
            command = option(command)
        return command

    return decorate


@cli.command(short_help="The thesis end to end on simulated records: configurations A and B.")
@click.option(
    "--out", "out_dir", default="hsiloop-demo", show_default=True, type=click.Path(file_okay=False), help=_OUT_HELP
)
@_run_options("demo")
def demo(out_dir: str, resume: bool, quiet: bool, workers: int | None) -> None:
    """Run the thesis end to end on the virtual laboratory: configurations A and B.

    Simulates impact tests of configuration A (empty, one person) and B (empty,
    P1-P3, the pairs), then runs the two example studies: calibration of the
    structure and of every candidate occupant model (PID, PI, PD, SDOF body,
    2DOF body; a PI per person on B), evidence by Vegas and by transitional
    MCMC, Bayes factors, the pairs predicted from the individuals, and the
    occupied natural frequencies and damping ratios. Writes report.html,
    summary.json, tables, figures and posteriors into --out.
    """
    from .demo import run_demo

    summary = run_demo(out_dir, resume=resume, progress=not quiet, workers=workers)
    _finish(summary, out_dir)


@cli.command(short_help="Run study files: calibration, evidence, groups, report.")
@click.argument("studies", nargs=-1, required=True, type=click.Path(dir_okay=False), metavar="STUDY...")
@click.option(
    "--out",
    "out_dir",
    default=None,
    type=click.Path(file_okay=False),
    help=_OUT_HELP + "  [default: results-<study file name>, or results for several]",
)
@_run_options(
    "run",
    workers_help="; the numbers do not depend on it.  [default: the number of cores, at most 4; with "
    "--scheduler, the cluster's threads]",
)
@click.option(
    "--scheduler",
    default=None,
    metavar="ADDRESS",
    help="Run the stages on a Dask distributed cluster (tcp://host:8786); needs hsiloop[dask]. "
    "Checkpoints and outputs are written here; the numbers are the same.",
)
def run(
    studies: tuple[str, ...], out_dir: str | None, resume: bool, quiet: bool, workers: int | None, scheduler: str | None
) -> None:
    """Run the studies described by the files STUDY... (TOML), as one graph of stages.

    Stages: empty structure (fit on D1, calibration on D2, check on D3); each
    candidate occupant model with the structure's posterior as prior; the
    evidence of each candidate by both methods; groups; outputs and report.
    """
    from .study import run_studies

    out = out_dir or (f"results-{Path(studies[0]).stem}" if len(studies) == 1 else "results")
    summary = run_studies(list(studies), out, resume=resume, progress=not quiet, workers=workers, scheduler=scheduler)
    _finish(summary, out)


def _section_command(prefix: str):
    """The arguments of a command that runs one study for one of its sections (STUDY, --out, run's options)."""

    def wrap(f):
        f = _run_options("run")(f)
        f = click.option(
            "--out",
            "out_dir",
            default=None,
            type=click.Path(file_okay=False),
            help=_OUT_HELP + f"  [default: {prefix}-<study file name>]",
        )(f)
        return click.argument("study", type=click.Path(dir_okay=False))(f)

    return wrap


def _run_section(study: str, out_dir: str | None, prefix: str, options: dict, *, present, missing: str) -> StudySummary:
    """Run STUDY as `run` does, refusing it first (one line) when the section the command is for is absent."""
    from .study import load_study, run_studies

    parsed = load_study(study)
    if not present(parsed):
        raise HsiloopError(f"{study}: {missing}; see examples/README.md for one")
    out = out_dir or f"{prefix}-{Path(study).stem}"
    summary = run_studies([parsed], out, **options)
    _finish(summary, out)
    return summary.studies[parsed.name]


@cli.command(short_help="Predict a study's [crowd]: its people on a modal structure, by crowd size.")
@_section_command("crowd")
def crowd(study: str, out_dir: str | None, resume: bool, quiet: bool, workers: int | None) -> None:
    """Run STUDY with its [crowd] section.

    The calibrations the crowd needs, then the crowd's occupied modes and FRF
    over draws, for each crowd size; the same checks, checkpoints and outputs
    as `run`.
    """
    options = {"resume": resume, "progress": not quiet, "workers": workers}
    result = _run_section(
        study, out_dir, "crowd", options, present=lambda s: s.crowd is not None, missing="no [crowd] section"
    )
    c = result.crowd
    if c is not None:
        click.echo(f"\nCrowd: {c.who}")
        for s in c.sizes:
            modes = "; ".join(f"{m.frequency_hz.median:.3f} Hz / {100 * m.damping_ratio.median:.2f} %" for m in s.modes)
            click.echo(f"  {s.n_people} people: {modes}")


@cli.command(short_help="Check a study's [[serviceability]] load cases on its calibrated occupied structures.")
@_section_command("serviceability")
def serviceability(study: str, out_dir: str | None, resume: bool, quiet: bool, workers: int | None) -> None:
    """Run STUDY with its [[serviceability]] load cases.

    The calibrations the load cases need, then each case's response on every
    model's occupied structure over its posterior draws, beside the occupant
    as mass only: the measure's median and 95 % interval, the probability of
    exceeding the limit and the verdict; the same checks, checkpoints and
    outputs as `run`.
    """
    options = {"resume": resume, "progress": not quiet, "workers": workers}
    result = _run_section(
        study,
        out_dir,
        "serviceability",
        options,
        present=lambda s: bool(s.serviceability),
        missing="no [[serviceability]] load case",
    )
    for name, case in (result.serviceability or {}).items():
        click.echo(f"\nServiceability, {name} (limit {case.limit:g}):")
        for model, m in case.models.items():
            click.echo(f"  {model}: {m.text}")
        for model, reason in case.failures.items():
            click.echo(f"  {model}: not checked: {reason}")


@cli.command(short_help="Validate a study file and its records; run nothing.")
@click.argument("study", type=click.Path(dir_okay=False))
def check(study: str) -> None:
    """Check the study file STUDY and its records without running anything."""
    from .study import load_study, prepare

    prepared = prepare(load_study(study))
    s = prepared.study
    click.echo(f"{study}: study '{s.name}' is valid")
    for name, cond in prepared.conditions.items():
        click.echo(f"  condition {name}: {len(cond.records)} records, {cond.observations[0].values.size} points each")
    click.echo(
        f"  structure: {s.structure.kind}; candidates: {', '.join(m.name for m in s.models)}"
        + (f"; groups: {', '.join(g.name for g in s.groups)}" if s.groups else "")
    )
    for warning in prepared.warnings:
        click.echo(f"  warning: {warning}")


@cli.command(short_help="Derive the structure's priors from its records; write them as an editable file.")
@click.argument("study", type=click.Path(dir_okay=False))
@click.option(
    "--out",
    "out_file",
    required=True,
    type=click.Path(dir_okay=False),
    help="The priors file to write (TOML); an existing file is not replaced without --force.",
)
@click.option("--force", is_flag=True, help="Replace an existing file.")
def priors(study: str, out_file: str, force: bool) -> None:
    """Derive the priors of STUDY's structure from its empty condition's D1 hits (thesis chapter 3.3).

    Peak picking of poles and zeros, damping by free decay and by half-power
    width, the mass by eq. 3.2 from [structure.inventory] (or the FRF's
    gain), stiffness from omega^2 m. Each entry says where its numbers came
    from. Use the file with  [structure] priors = { file = "OUT" }, or let a
    study derive them itself with  priors = "from_records".
    """
    from .io.atomic import atomic_write_text
    from .study import load_study
    from .study.prepare import record_priors

    target = Path(out_file)
    if target.exists() and not force:
        raise HsiloopError(f"--out: {target} exists; choose another name or pass --force to replace it")
    if not target.parent.is_dir():
        raise HsiloopError(f"--out: the folder {str(target.parent)!r} does not exist")
    derived = record_priors(load_study(study))
    atomic_write_text(target, derived.to_toml())
    click.echo(
        f"Wrote the priors of the {derived.model} structure to {target} (from {len(derived.hits)} hit(s) of "
        f"condition '{derived.condition}')"
    )
    for entry in derived.entries:
        click.echo(
            f"  {entry.parameter}: {entry.spec['distribution']} "
            + ", ".join(f"{k}={v:.4g}" for k, v in entry.spec.items() if k != "distribution")
            + f"  [{entry.source}]"
        )
    for note in derived.notes:
        click.echo(f"  note: {note}")


@cli.command(short_help="Write a virtual-lab study's records as files, with a study that reads them.")
@click.argument("study", type=click.Path(dir_okay=False))
@click.option("--out", "out_dir", required=True, type=click.Path(file_okay=False), help="A new or empty folder.")
@click.option(
    "--format",
    "fmt",
    type=click.Choice(["csv", "uff58"]),
    default="csv",
    show_default=True,
    help="File format of the records.",
)
def simulate(study: str, out_dir: str, fmt: str) -> None:
    """Write the virtual-lab records of STUDY as files, with a study file that reads them.

    Then `hsiloop run OUT/study.toml` runs the same study from the files.
    """
    from .study import load_study
    from .study.files import write_simulated_study

    parsed = load_study(study)
    files = write_simulated_study(parsed, Path(study).read_text(encoding="utf-8"), out_dir, fmt)
    click.echo(f"Wrote {len(files) - 1} records and {files[-1]} (run it with: hsiloop run {files[-1]})")


@cli.command(short_help="Write the windowed FRF of every record of a study.")
@click.argument("study", type=click.Path(dir_okay=False))
@click.option("--out", "out_dir", required=True, type=click.Path(file_okay=False), help="A new or empty folder.")
@click.option(
    "--format",
    "fmt",
    type=click.Choice(["csv", "uff58"]),
    default="csv",
    show_default=True,
    help="File format of the FRFs.",
)
def frf(study: str, out_dir: str, fmt: str) -> None:
    """Write the FRF (H1, H2, coherence) of every record of STUDY, windowed as the study says."""
    from .study import load_study, prepare
    from .study.files import write_frfs

    files = write_frfs(prepare(load_study(study)), out_dir, fmt)
    click.echo(f"Wrote {len(files)} FRF files to {out_dir}/")


def _terminated(signum, frame) -> None:
    raise KeyboardInterrupt  # a kill ends like Ctrl-C: pool shut down, message, exit 130


def main(argv: list[str] | None = None) -> int:
    """Entry point: run the CLI, turning bad input into one line and exit status 2.

    Parameters
    ----------
    argv : list of str, optional
        The arguments (default: the process' own).

    Returns
    -------
    int
        The exit status: 0 done, 1 a stage failed, 2 bad input, 130 interrupted.
    """
    import signal

    previous = signal.getsignal(signal.SIGTERM) if _in_main_thread() else None
    if previous is not None:
        signal.signal(signal.SIGTERM, _terminated)
    try:
        return _main(argv)
    finally:
        if previous is not None:
            signal.signal(signal.SIGTERM, previous)


def _main(argv: list[str] | None) -> int:
    try:
        cli.main(args=argv, prog_name="hsiloop", standalone_mode=False)
    except HsiloopError as exc:
        click.echo(f"hsiloop: error: {_one_line(str(exc))}", err=True)
        return 2
    except click.exceptions.Abort:
        click.echo("hsiloop: interrupted; completed stages are checkpointed, continue with --resume", err=True)
        return 130
    except click.ClickException as exc:
        click.echo(f"hsiloop: error: {_one_line(exc.format_message())}", err=True)
        return 2
    except KeyboardInterrupt:
        click.echo("hsiloop: interrupted; completed stages are checkpointed, continue with --resume", err=True)
        return 130
    return 0


def _in_main_thread() -> bool:
    """Signal handlers can only be set from the main thread (not when embedded in a worker thread)."""
    import threading

    return threading.current_thread() is threading.main_thread()


def _one_line(text: str) -> str:
    return " ".join(text.split())


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
