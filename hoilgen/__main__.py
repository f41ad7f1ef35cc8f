"""``python -m hoilgen`` runs the ``hoilgen`` command line."""

from hoilgen.cli import main

main()
