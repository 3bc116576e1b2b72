"""antleg: understand, tune and drive a four-DoF parallel robot leg."""

from __future__ import annotations

__version__ = "0.1.0"
