"""The `momo` command. Subcommands parse arguments and call library functions; nothing else lives here."""

from __future__ import annotations

import logging
import os
import sys
from typing import Annotated

import typer

from momo_tools.cli.cache import cache_app
from momo_tools.cli.common import DEBUG_VARIABLE
from momo_tools.cli.convert import convert
from momo_tools.cli.eval import eval_app
from momo_tools.cli.export import export
from momo_tools.cli.generate import generate
from momo_tools.cli.help import PlainHelpCommand
from momo_tools.cli.info import info
from momo_tools.cli.invert import invert
from momo_tools.cli.render import render
from momo_tools.cli.train import train
from momo_tools.cli.transfer import transfer
from momo_tools.cli.view import view

app = typer.Typer(
    name="momo",
    help="Zero-shot motion transfer with pre-trained motion diffusion models, as file-based commands.",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
    rich_markup_mode=None,
)


def _print_version(value: bool) -> None:
    if value:
        from momo_tools import __version__

        print(f"momo {__version__}")
        raise typer.Exit()


@app.callback()
def main(
    version: Annotated[
        bool, typer.Option("--version", callback=_print_version, is_eager=True, help="Print the version and exit.")
    ] = False,
    debug: Annotated[
        bool, typer.Option("--debug", help="On a failure, show its traceback instead of one line (also MOMO_DEBUG=1).")
    ] = False,
) -> None:
    """momo: convert, invert, transfer and export motions (HumanML3D features, BVH, SMPL)."""
    if debug:
        os.environ[DEBUG_VARIABLE] = "1"


app.command(no_args_is_help=True, cls=PlainHelpCommand)(convert)
app.command(no_args_is_help=True, cls=PlainHelpCommand)(export)
app.command(no_args_is_help=True, cls=PlainHelpCommand)(render)
app.command(no_args_is_help=True, cls=PlainHelpCommand)(invert)
app.command(no_args_is_help=True, cls=PlainHelpCommand)(generate)
app.command(no_args_is_help=True, cls=PlainHelpCommand)(transfer)
app.command(no_args_is_help=True, cls=PlainHelpCommand)(train)
app.command(no_args_is_help=True, cls=PlainHelpCommand)(info)
app.command(no_args_is_help=True, cls=PlainHelpCommand)(view)
app.add_typer(cache_app, name="cache")
app.add_typer(eval_app, name="eval")


def run() -> None:
    """The console entry point: the app, then an immediate exit once its output is flushed. An ordinary interpreter
    exit after torch is imported spends about 0.4 s tearing modules down (measured: `python -c "import torch"` 1.43 s,
    1.05 s with os._exit); by then nothing is left to do: every file is written and closed and every temporary folder
    removed in its own `with`. An exception that is a bug propagates as usual, traceback and all."""
    try:
        app()
        code: object = 0
    except SystemExit as done:
        code = done.code
    logging.shutdown()
    if isinstance(code, str):  # sys.exit("message"), as click may end
        print(code, file=sys.stderr)
        code = 1
    try:
        sys.stdout.flush()
        sys.stderr.flush()
    except OSError:  # a reader that went away (momo ... | head): nothing more to say to it
        pass
    os._exit(code if isinstance(code, int) else 0 if code is None else 1)


if __name__ == "__main__":
    run()
