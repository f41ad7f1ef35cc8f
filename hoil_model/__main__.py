"""``python -m hoil_model`` runs the ``hoil`` command line."""

from hoil_model.cli import main

main()
