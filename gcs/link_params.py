"""Parameters over a :class:`gcs.link.VehicleLink` (shell: clock, pymavlink).

PARAM_REQUEST_READ / PARAM_SET / PARAM_REQUEST_LIST with retries (every
:data:`PARAM_RETRY_S`). A set is verified by the PARAM_VALUE echo; a refusal (the
vehicle answers with its old value and a STATUSTEXT) raises :class:`ParamError` with the
vehicle's reason. Integer parameters travel C-cast in the float for ArduPilot and
byte-wise otherwise (``VehicleLink.bytewise_params``, set from the heartbeat).
:class:`ParamsMixin` is the parameter half of ``VehicleLink``.
"""

from __future__ import annotations

import difflib
import fnmatch
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

from pymavlink.dialects.v20 import common as mavlink

from .commands import (
    check_param_name,
    decode_param_value,
    echo_matches,
    encode_param_value,
    format_value,
)

__all__ = ["PARAM_RETRY_S", "ParamError", "ParamValue", "ParamsMixin"]

M = mavlink
PARAM_RETRY_S = 1.0
"""Wait for a PARAM_VALUE before asking again [s]."""
SUGGEST_LIST_S = 5.0
"""Longest read of the parameter list for the names close to an unknown one [s]."""
REFUSAL_WAIT_S = 0.3
"""How long to wait after a wrong echo for the STATUSTEXT that explains it [s]."""



class ParamError(RuntimeError):
    """An unknown parameter, a refused value or no answer."""


@dataclass(frozen=True)
class ParamValue:
    """One parameter as the vehicle reports it: ``name``, ``value``, MAV_PARAM_TYPE
    ``param_type``, ``index`` and the vehicle's parameter ``count``."""

    name: str
    value: float
    param_type: int
    index: int
    count: int

    def __str__(self) -> str:
        return f"{self.name} = {format_value(self.value)}"


class ParamsMixin:
    """The parameter half of :class:`gcs.link.VehicleLink` (needs ``conn``, ``state``,
    ``target_system``, ``target_component``, ``bytewise_params``, ``poll``,
    ``wait_state``)."""

    conn: Any
    state: Any
    target_system: int
    target_component: int
    bytewise_params: bool

    if TYPE_CHECKING:  # provided by VehicleLink
        def poll(self, timeout_s: float = 0.0) -> list[Any]: ...
        def wait_state(self, predicate: Callable[[Any], bool], timeout_s: float) -> bool: ...

    def _poll_until(self, until_s: float) -> list[Any]:
        """Poll until a message arrives or ``until_s`` (monotonic) passes."""
        return self.poll(max(0.0, min(until_s - time.monotonic(), 0.1)))

    def _param_value(self, msg: Any) -> ParamValue:
        value = decode_param_value(msg.param_value, msg.param_type, bytewise=self.bytewise_params)
        name = msg.param_id if isinstance(msg.param_id, str) else msg.param_id.decode()
        return ParamValue(name.split("\x00", 1)[0], value, int(msg.param_type),
                          int(msg.param_index), int(msg.param_count))

    def _param_messages(self, msgs: list[Any]) -> list[ParamValue]:
        return [self._param_value(m) for m in msgs
                if m.get_type() == "PARAM_VALUE" and m.get_srcSystem() == self.target_system]

    def _param_request(self, name: str, *, retries: int, action: Any,
                       match: Any) -> ParamValue:
        """Send ``action()`` until a PARAM_VALUE for ``name`` passes ``match`` or a
        STATUSTEXT naming the parameter says why not."""
        sent_at = time.monotonic()
        for _ in range(retries + 1):
            action()
            end = time.monotonic() + PARAM_RETRY_S
            while time.monotonic() < end:
                for p in self._param_messages(self._poll_until(end)):
                    if p.name == name:
                        return match(p)
                why = self._param_refusal(name, sent_at)
                if why:
                    raise ParamError(why)
        raise ParamError(f"{name}: no answer from vehicle {self.target_system} "
                         f"after {retries + 1} attempts")

    def _param_refusal(self, name: str, since_s: float) -> str:
        for t in reversed(self.state.texts_since(since_s)):
            if t.text.startswith("Param") and name in t.text.upper():
                return t.text
        return ""

    def param_get(self, name: str, *, retries: int = 3) -> ParamValue:
        """The vehicle's value of parameter ``name`` (PARAM_REQUEST_READ).

        Raises
        ------
        ParamError
            Unknown name (with the vehicle's reason) or no answer.
        """
        pid = check_param_name(name)
        try:
            return self._param_request(
                pid, retries=retries,
                action=lambda: self.conn.mav.param_request_read_send(
                    self.target_system, self.target_component, pid.encode(), -1),
                match=lambda p: p)
        except ParamError as exc:
            if "unknown parameter" not in str(exc):
                raise
            raise ParamError(f"unknown parameter {pid}{self._close_names(pid)}") from None

    def _close_names(self, name: str) -> str:
        """"; did you mean ...?" with the vehicle's parameters closest to ``name`` (its
        list, read within a few seconds), or "" when none is close or the list fails."""
        try:
            names = list(self.param_list(timeout_s=SUGGEST_LIST_S))
        except ParamError:
            return ""
        close = difflib.get_close_matches(name, names, n=3, cutoff=0.6)
        return f"; did you mean {' or '.join(close)}?" if close else ""

    def param_set(self, name: str, value: float, *, retries: int = 3) -> ParamValue:
        """Set parameter ``name`` to ``value`` and verify the vehicle's echo.

        Raises
        ------
        ParamError
            Unknown name, a value the vehicle refuses (its reason, e.g. "out of range"),
            an echo of another value, or no answer.
        """
        current = self.param_get(name, retries=retries)
        wire = encode_param_value(value, current.param_type, bytewise=self.bytewise_params)

        def check(p: ParamValue) -> ParamValue:
            if echo_matches(value, p.value, p.param_type):
                return p
            self.wait_state(lambda s: bool(self._param_refusal(current.name, sent_at)),
                            REFUSAL_WAIT_S)
            why = self._param_refusal(current.name, sent_at)
            raise ParamError(why or f"{current.name}: the vehicle kept {format_value(p.value)}"
                             f" instead of {format_value(value)}")

        sent_at = time.monotonic()
        return self._param_request(
            current.name, retries=retries,
            action=lambda: self.conn.mav.param_set_send(
                self.target_system, self.target_component, current.name.encode(), wire,
                current.param_type),
            match=check)

    def param_list(self, pattern: str | None = None, *, timeout_s: float = 20.0
                   ) -> dict[str, ParamValue]:
        """All parameters (or those whose name matches the glob ``pattern``), by name.

        Missing ones after the list are asked for one by one until ``timeout_s`` [s].
        """
        seen: dict[int, ParamValue] = {}
        count = None
        end = time.monotonic() + timeout_s
        self.conn.mav.param_request_list_send(self.target_system, self.target_component)
        quiet_until = time.monotonic() + PARAM_RETRY_S
        while count is None or len(seen) < count:
            now = time.monotonic()
            if now >= end:
                got = f"{len(seen)} of {count}" if count is not None else "none"
                raise ParamError(f"parameter list incomplete after {timeout_s:g} s ({got})")
            new = self._param_messages(self._poll_until(min(end, quiet_until)))
            for p in new:
                if 0 <= p.index < p.count:
                    seen[p.index] = p
                    count = p.count
            if new:
                quiet_until = time.monotonic() + PARAM_RETRY_S
            elif time.monotonic() >= quiet_until:
                self._request_missing(seen, count)
                quiet_until = time.monotonic() + PARAM_RETRY_S
        out = {p.name: p for p in seen.values()}
        if pattern:
            out = {k: v for k, v in out.items() if fnmatch.fnmatchcase(k, pattern.upper())}
        return dict(sorted(out.items()))

    def _request_missing(self, seen: dict[int, ParamValue], count: int | None) -> None:
        if count is None:
            self.conn.mav.param_request_list_send(self.target_system, self.target_component)
            return
        for index in [i for i in range(count) if i not in seen][:20]:
            self.conn.mav.param_request_read_send(self.target_system, self.target_component,
                                                  b"", index)
