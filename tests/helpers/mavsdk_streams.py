"""MAVSDK's telemetry streams (async generators) read with a bounded wait."""

from __future__ import annotations

import asyncio


async def first(agen, accept, timeout_s: float, what: str):
    """The first item of the async generator ``agen`` that ``accept`` takes."""
    async def scan():
        async for item in agen:
            if accept(item):
                return item
        return None
    try:
        return await asyncio.wait_for(scan(), timeout_s)
    except asyncio.TimeoutError:
        raise AssertionError(f"MAVSDK: no {what} within {timeout_s} s") from None
    finally:
        await agen.aclose()
