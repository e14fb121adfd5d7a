"""Process entry point of the plant (filled in by the MAVLink SITL issue)."""

from __future__ import annotations

import sys


def main(argv: list[str] | None = None) -> int:
    print("usage: quad-sim ... (not available yet in this version)", file=sys.stderr)
    return 2


if __name__ == "__main__":
    sys.exit(main())
