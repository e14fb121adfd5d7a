"""The flight controller's own vehicle files: what it believes about each preset.

A real autopilot is never handed the vehicle's true constants; it is configured (PX4's
airframe files and CA_* / THR_MDL_FAC parameters, ArduPilot's frame parameters). These
files are that configuration for the vehicles the project ships, one TOML file per
preset in ``firmware_py/vehicles/`` (the keys of :meth:`VehicleConfig.from_dict`). That
they describe the plant presets of the same names is a test, not an import:
``python -m firmware_py`` never loads the plant's code.
"""

from __future__ import annotations

from importlib import resources

from .config import VehicleConfig

__all__ = ["load_vehicle", "vehicle_presets"]

_FOLDER = "vehicles"


def vehicle_presets() -> list[str]:
    """Names of the shipped vehicle files (``report``, ``quad250``, ...)."""
    folder = resources.files("firmware_py") / _FOLDER
    return sorted(p.name[:-5] for p in folder.iterdir() if p.name.endswith(".toml"))


def load_vehicle(name: str) -> VehicleConfig:
    """The shipped vehicle file ``name``.

    Raises
    ------
    ValueError
        No such preset (the message lists them and says how to give another vehicle).
    """
    path = resources.files("firmware_py") / _FOLDER / f"{name}.toml"
    if "/" in name or "\\" in name or not path.is_file():
        raise ValueError(f"no flight-controller vehicle file for {name!r}: the presets are "
                         f"{', '.join(vehicle_presets())}; for another vehicle give "
                         "--vehicle FILE (a vehicle TOML)")
    return VehicleConfig.from_toml(path.read_text(encoding="utf-8"))
