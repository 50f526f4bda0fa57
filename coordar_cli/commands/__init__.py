"""Subcommands of the ``coordar`` CLI (application layer: may use every package)."""
