"""Process entry point (filled in by the MAVLink SITL issue)."""

from __future__ import annotations

import sys


def main(argv: list[str] | None = None) -> int:
    prog = "quad-fc" if "firmware_py" == "firmware_py" else "quad-gcs"
    print(f"usage: {prog} ... (not available yet in this version)", file=sys.stderr)
    return 2


if __name__ == "__main__":
    sys.exit(main())
