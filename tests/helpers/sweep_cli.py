"""``quadsitl`` whose sweeps fly :func:`helpers.sweep_cases.paced_fly` instead of real
flights: the command line, its signal handling, the embedded cluster and the journal as
they are, at almost no CPU per case. Run as ``python -m helpers.sweep_cli sweep ...``
with the tests folder on PYTHONPATH (the workers import the case function from there)."""

from __future__ import annotations

import sys

if __name__ == "__main__":
    import quadsitl.sweep.engine as engine
    from helpers.sweep_cases import paced_fly
    from quadsitl.cli import main

    engine._default_fly = lambda: paced_fly  # the one difference from quadsitl
    sys.exit(main(sys.argv[1:]))
