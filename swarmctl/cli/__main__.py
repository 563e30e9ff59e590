"""``python -m swarmctl.cli``: the same as the ``swarmctl`` script."""

from swarmctl.cli.app import main

main()
