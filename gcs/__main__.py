"""``python -m gcs`` / ``quad-gcs``: the ground-station command line (see :mod:`gcs.cli`)."""

from __future__ import annotations

import sys

from .cli import build_parser, main

__all__ = ["build_parser", "main"]

if __name__ == "__main__":
    sys.exit(main())
