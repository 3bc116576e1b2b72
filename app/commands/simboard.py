"""`antleg simboard`: (being built)."""

from __future__ import annotations

import argparse

HELP = "simboard (not available yet)"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """No options yet."""


def run(args: argparse.Namespace) -> int:
    """Not available yet."""
    from app.cli import UsageError

    raise UsageError("simboard is not available yet")
