"""Subcommands of the ``hjgames`` command line (see ``training.cli``)."""
