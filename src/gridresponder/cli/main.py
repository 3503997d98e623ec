"""The ``gridresponder`` command line. The only place that prints."""

from __future__ import annotations

import logging
import sys

import typer

from gridresponder.errors import GridResponderError
from gridresponder.threads import limit_threads

app = typer.Typer(
    name="gridresponder",
    help="Cyber-physical optimal response engine for power grids.",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
    # plain help: Rich markup would eat every ``[...]`` of a help text ("sweep TOML ([sweep])")
    rich_markup_mode=None,
)
_registered = False


def _register() -> None:
    """Attach the sub-commands (kept in one place so the order of --help is stable); once."""
    global _registered
    if _registered:
        return
    _registered = True
    from gridresponder.cli import (
        commands_agents,
        commands_bench,
        commands_casegen,
        commands_dnp3,
        commands_env,
        commands_fusion,
        commands_grid,
        commands_hmi,
        commands_respond,
        commands_rid,
        commands_scenarios,
        commands_sweep,
    )

    commands_respond.register(app)
    commands_grid.register(app)
    commands_casegen.register(app)
    commands_env.register(app)
    commands_agents.register(app)
    commands_sweep.register(app)
    commands_rid.register(app)
    commands_dnp3.register(app)
    commands_fusion.register(app)
    commands_hmi.register(app)
    commands_bench.register(app)
    commands_scenarios.register(app)


def main() -> None:
    """Entry point: run the app; bad input is one line on stderr and exit code 2."""
    logging.basicConfig(level=logging.WARNING, format="%(levelname)s %(name)s: %(message)s")
    limit_threads(torch=False)  # gridresponder.threads says why
    _register()
    try:
        code = app(standalone_mode=False)
        if code == 130:  # click turns Ctrl-C into its exit code when not standalone
            typer.echo("interrupted", err=True)
        if isinstance(code, int) and code:
            sys.exit(code)
    except GridResponderError as exc:
        typer.echo(f"error: {exc}", err=True)
        sys.exit(2)
    except typer.Exit as exc:
        sys.exit(exc.exit_code)
    except (typer.Abort, KeyboardInterrupt):
        typer.echo("interrupted", err=True)
        sys.exit(130)
    except OSError as exc:  # a path the checks could not foresee (too long, /proc, a link...)
        where = f": {exc.filename}" if exc.filename else ""
        typer.echo(f"error: {exc.strerror or exc}{where}", err=True)
        sys.exit(2)
    except UnicodeError as exc:
        typer.echo(f"error: input is not valid text: {exc}", err=True)
        sys.exit(2)
    except Exception as exc:
        # usage errors (typer vendors its own click: match the interface, not the class)
        format_message = getattr(exc, "format_message", None)
        if callable(format_message):
            typer.echo(f"error: {' '.join(str(format_message()).split())}", err=True)
            sys.exit(int(getattr(exc, "exit_code", 2)) or 2)
        raise


if __name__ == "__main__":
    main()
