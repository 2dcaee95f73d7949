"""The `momo` command. Subcommands parse arguments and call library functions; nothing else lives here."""

from __future__ import annotations

import typer

from momo_tools.cli.convert import convert
from momo_tools.cli.export import export
from momo_tools.cli.generate import generate
from momo_tools.cli.invert import invert
from momo_tools.cli.render import render
from momo_tools.cli.train import train
from momo_tools.cli.transfer import transfer

app = typer.Typer(
    name="momo",
    help="Zero-shot motion transfer with pre-trained motion diffusion models, as file-based commands.",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
)


@app.callback()
def main() -> None:
    """momo: convert, invert, transfer and export motions (HumanML3D features, BVH, SMPL)."""


app.command(no_args_is_help=True)(convert)
app.command(no_args_is_help=True)(export)
app.command(no_args_is_help=True)(render)
app.command(no_args_is_help=True)(invert)
app.command(no_args_is_help=True)(generate)
app.command(no_args_is_help=True)(transfer)
app.command(no_args_is_help=True)(train)

if __name__ == "__main__":
    app()
