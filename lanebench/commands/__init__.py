"""Subcommands of the ``lanebench`` CLI, one module each (see :mod:`lanebench.cli`)."""
