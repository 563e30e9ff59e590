"""What the command modules share: the Typer ``app`` they register on, the consoles, the options
several commands take, and the one handler of ``SwarmctlError`` (docs/architecture.md#errors)."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer
from rich.console import Console

from swarmctl.core.errors import SwarmctlError

out = Console(highlight=False, soft_wrap=True)
err = Console(stderr=True, highlight=False, soft_wrap=True)


def _no_type_for_flags() -> None:
    """Help lists an on/off flag as ``--force``, not ``--force <bool>``: Typer 0.29 prints a
    type for every option, flags (and its own ``--help``) included."""
    option = getattr(typer.core, "TyperOption", None)
    shown = getattr(option, "display_type_rich", None)
    if shown is None or getattr(shown, "_swarmctl", False):
        return

    def display_type_rich(self, ctx):
        return None if getattr(self, "is_bool_flag", False) and self.is_flag else shown(self, ctx)

    display_type_rich._swarmctl = True  # type: ignore[attr-defined]  # marks the patch, read above
    option.display_type_rich = display_type_rich  # type: ignore[union-attr]  # shown is not None: option exists


_no_type_for_flags()


class Commands(typer.core.TyperGroup):
    """The command group: a ``SwarmctlError`` from any command is its lines on stderr and its exit code."""

    def invoke(self, ctx):
        try:
            return super().invoke(ctx)
        except SwarmctlError as exc:
            for line in exc.lines:
                err.print(f"error: {line}", markup=False, soft_wrap=True)
            raise typer.Exit(exc.code) from None


app = typer.Typer(
    name="swarmctl",
    cls=Commands,
    help="Experiments in broadcast control of self-propelled micro-robot swarms.\n\n"
    "Example: `swarmctl run experiments/greedy.yaml controller.tol=0.01`, then "
    "`swarmctl show results/greedy` and `rerun results/greedy/recordings/*.rrd`.",
    no_args_is_help=True,
    add_completion=True,  # --install-completion / --show-completion, Typer's own
    context_settings={"help_option_names": ["-h", "--help"]},
    pretty_exceptions_enable=False,
    rich_markup_mode="markdown",
)

ResultsArg = Annotated[Path, typer.Argument(metavar="RESULTS_DIR", help="A results directory.", show_default=False)]
JsonOption = Annotated[bool, typer.Option("--json", help="Print one JSON object on stdout instead (its shape: "
                                          "docs/json-output.md).")]
