"""Argument types of the plant process (``quad-sim``) alone; those both process shells
take are `quadbase.process_args`. Each turns a bad value into argparse's one-line error."""

from __future__ import annotations

import argparse
import json
from typing import TYPE_CHECKING

from quadbase.process_args import non_negative

if TYPE_CHECKING:
    from quadbase.faults import Fault

__all__ = ["drop_rate", "fault_spec"]


def drop_rate(text: str) -> float:
    """A fraction of datagrams to lose, in [0, 1)."""
    v = non_negative(text)
    if v >= 1.0:
        raise argparse.ArgumentTypeError(f"must be in [0, 1), got {text!r}")
    return v


def fault_spec(text: str) -> tuple[float, Fault]:
    """``T=TABLE``: a fault (a JSON table as a scenario's ``fault``) at sim time T [s]."""
    from quadbase.faults import fault_from_dict  # numpy: loaded only when the option is given

    at, sep, table = text.partition("=")
    if not sep:
        raise argparse.ArgumentTypeError(
            f'expected T=JSON, e.g. 5=\'{{"kind": "motor", "index": 0}}\', got {text!r}')
    t = non_negative(at)
    try:
        return t, fault_from_dict(json.loads(table))
    except json.JSONDecodeError as exc:
        raise argparse.ArgumentTypeError(f"fault at {t:g} s: not JSON: {exc}") from None
    except ValueError as exc:
        raise argparse.ArgumentTypeError(f"fault at {t:g} s: {exc}") from None
