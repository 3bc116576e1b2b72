"""`antleg ports`: (being built)."""

from __future__ import annotations

import argparse

HELP = "ports (not available yet)"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """No options yet."""


def run(args: argparse.Namespace) -> int:
    """Not available yet."""
    from app.cli import UsageError

    raise UsageError("ports is not available yet")
