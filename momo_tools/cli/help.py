"""Help pages that read like a normal command line's: `INPUT...` and `--out PATH`, not Python type names."""

from __future__ import annotations

from typer.core import TyperCommand


def _argument_label(param) -> str:
    name = param.metavar or param.name.upper()
    return name + ("..." if param.nargs != 1 else "")


class PlainHelpCommand(TyperCommand):
    """A command whose usage line and help list arguments by their metavar, options by their records."""

    def collect_usage_pieces(self, ctx) -> list[str]:
        pieces = [self.options_metavar] if self.options_metavar else []
        for param in self.get_params(ctx):
            if param.param_type_name == "argument":
                label = _argument_label(param)
                pieces.append(label if param.required else f"[{label}]")
        return pieces

    def format_options(self, ctx, formatter) -> None:
        params = self.get_params(ctx)
        arguments = [
            (_argument_label(p), p.help or "") for p in params if p.param_type_name == "argument" and not p.hidden
        ]
        options = [
            record for p in params if p.param_type_name == "option" for record in [p.get_help_record(ctx)] if record
        ]
        for title, rows in (("Arguments", arguments), ("Options", options)):
            if rows:
                with formatter.section(title):
                    formatter.write_dl(rows)
