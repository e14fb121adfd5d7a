"""``python -m quadsitl``: the command line (`quadsitl.cli`)."""

import sys

try:
    from .cli import main
except KeyboardInterrupt:  # Ctrl-C while Python loads the command line: no traceback
    print("quadsitl: interrupted (SIGINT)", file=sys.stderr)
    sys.exit(130)

sys.exit(main())
