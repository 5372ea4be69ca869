"""``python -m demosift`` runs the command line."""

from demosift.cli import main

main()
