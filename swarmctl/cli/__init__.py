"""The ``swarmctl`` command line (Typer): ``app`` holds one small function per command."""

from swarmctl.cli.app import app, main

__all__ = ["app", "main"]
