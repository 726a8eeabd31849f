"""The ``cohesion-sa`` command line.

Each command group lives in its own module under this package and exposes ``register(app)``;
this module only assembles them and turns expected errors into one clear line (exit code 2)
instead of a traceback.
"""

from __future__ import annotations

import importlib
import sys

import typer

# Modules that register commands; each defines ``register(app: typer.Typer) -> None``.
COMMAND_MODULES = ("tensile", "runs", "analysis", "study", "gap")

app = typer.Typer(
    name="cohesion-sa",
    help="Sensitivity analysis, surrogates and sim-to-real gap diagnosis for bonded-particle "
    "DEM models of cohesive soil.",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
)



@app.callback()
def _root() -> None:
    """Sensitivity, surrogates and gap diagnosis for bonded-particle DEM of cohesive soil."""


for _name in COMMAND_MODULES:
    try:
        _mod = importlib.import_module(f"{__name__}.{_name}")
    except ModuleNotFoundError as _err:  # a command group not written yet
        if _err.name != f"{__name__}.{_name}":
            raise
        continue
    _mod.register(app)


@app.command()
def version() -> None:
    """Print the package version."""
    from cohesion_sa import __version__

    typer.echo(__version__)


class UserError(Exception):
    """An error caused by the user's input; printed as one line."""


EXPECTED_ERRORS = (UserError, ValueError, FileNotFoundError, KeyError, PermissionError)


def main(argv: list[str] | None = None) -> int:
    """Entry point: run the app, print expected errors as ``error: ...`` and exit 2."""
    try:
        app(args=argv, standalone_mode=False)
    except SystemExit as exc:  # typer/click --help and usage errors
        return int(exc.code or 0)
    except typer.Abort:
        typer.echo("aborted", err=True)
        return 1
    except EXPECTED_ERRORS as exc:
        msg = exc.args[0] if isinstance(exc, KeyError) and exc.args else exc
        typer.echo(f"error: {msg}", err=True)
        return 2
    except Exception as exc:
        # click's usage errors (typer may vendor click, so match by behaviour, not by class)
        if hasattr(exc, "show") and hasattr(exc, "exit_code"):
            exc.show()
            return int(exc.exit_code)
        raise
    return 0


if __name__ == "__main__":
    sys.exit(main())
