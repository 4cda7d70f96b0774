"""The ``hsiloop`` command line."""

from __future__ import annotations

import logging
import sys

import click

from . import __version__
from .errors import HsiloopError

__all__ = ["cli", "main"]


@click.group(context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(__version__, prog_name="hsiloop")
@click.option("-v", "--verbose", is_flag=True, help="Log what the library does.")
def cli(verbose: bool) -> None:
    """hsiloop: people standing on a structure, modelled as feedback controllers.

    Start with `hsiloop demo`, which needs no input files.
    """
    logging.basicConfig(level=logging.INFO if verbose else logging.WARNING, format="%(levelname)s %(name)s: %(message)s")


@cli.command()
@click.option(
    "--out",
    "out_dir",
    default="hsiloop-demo",
    show_default=True,
    type=click.Path(file_okay=False),
    help="Folder for the demo's CSV tables and PNG figures.",
)
def demo(out_dir: str) -> None:
    """Show the thesis' configurations A and B, empty and occupied.

    Prints each configuration's natural frequencies and damping ratios, empty
    and with the occupants fitted in the thesis (PI, PID, PD controllers, an
    SDOF body, a plain mass; persons P1-P3 alone and in pairs), and writes
    their accelerances as CSV and PNG.
    """
    from .demo import run_demo

    text, files = run_demo(out_dir)
    click.echo(text)
    click.echo("")
    click.echo(f"Wrote {len(files)} files to {out_dir}/:")
    for f in files:
        click.echo(f"  {f}")


def main(argv: list[str] | None = None) -> int:
    """Entry point: run the CLI, turning bad input into one line and exit status 2."""
    try:
        cli.main(args=argv, prog_name="hsiloop", standalone_mode=False)
    except HsiloopError as exc:
        click.echo(f"hsiloop: error: {exc}", err=True)
        return 2
    except click.exceptions.Abort:
        click.echo("hsiloop: aborted", err=True)
        return 130
    except click.ClickException as exc:
        click.echo(f"hsiloop: error: {exc.format_message()}", err=True)
        return 2
    return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
