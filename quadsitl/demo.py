"""The demo: the report's flights, and an open-loop flight of the plant alone.

``closed_loop_demo`` flies :data:`DEMO_FLIGHTS`, each into its own run folder: a whole
mission (take off, altitude step, roll and pitch doublets, yaw step, land), the report's
altitude step with the report's gains, its roll step and its trajectory with the tuned
gains. By default each goes through the plant and flight-controller processes in
lockstep (run folders with ``flight.tlog``, see `quadsitl.flight`); ``stack=False``
flies them in process. ``open_loop_demo`` schedules rotor speeds by hand around the
hover speed (no controller), which shows the plant's physics on its own.
"""

from __future__ import annotations

import csv
from pathlib import Path

from simulator.airframe import get_airframe
from simulator.plant import Plant

DEMO_FLIGHTS = (
    ("demo-mission", "default"),
    ("report-altitude-step", "report"),
    ("report-roll-step", "default"),
    ("report-trajectory", "default"),
)


class DemoStoppedError(RuntimeError):
    """The closed-loop demo stopped before its last flight.

    Attributes
    ----------
    reason : str
        Why the flight stopped (``"interrupted (SIGTERM)"``, a process that died, ...).
    interrupted : str or None
        The signal's name when SIGINT or SIGTERM stopped it, else None (a failure).
    folder : Path
        The run folder of the flight it stopped: written from what was flown (see
        `quadsitl.flight`; ``metrics.json`` says ``complete`` false), or as far as its
        writing got when the signal came while it was written.
    done : list of Path
        The run folders of the flights finished before it.
    """

    def __init__(self, reason: str, interrupted: str | None, folder: Path,
                 done: list[Path]) -> None:
        super().__init__(reason)
        self.reason, self.interrupted, self.folder, self.done = reason, interrupted, folder, done

    def summary(self) -> str:
        """One line: what the demo left."""
        done = ", ".join(str(d) for d in self.done) or "none"
        return (f"demo stopped in flight {len(self.done) + 1} of {len(DEMO_FLIGHTS)}: "
                f"partial run folder {self.folder}; finished: {done}")


def closed_loop_demo(out_dir: Path, airframe: str = "report", stack: bool = True):
    """Fly :data:`DEMO_FLIGHTS` into ``out_dir/<scenario>-<gains>``; yield summary lines.

    ``stack``: through the plant and flight-controller processes in lockstep (default),
    else in process.

    Raises
    ------
    DemoStoppedError
        A flight was cut short (SIGINT or SIGTERM turned into a KeyboardInterrupt, a
        process of the stack that died, a timeout): its partial folder is written, and
        the folders of the flights before it are complete.
    """
    from .flight import fly_to_folder
    from .runner import RunConfig, RunStoppedError, interrupt_name

    done: list[Path] = []
    for scenario, gains in DEMO_FLIGHTS:
        folder = Path(out_dir) / f"{scenario}-{gains}"
        try:
            m = fly_to_folder(scenario, RunConfig(gains=gains, airframe=airframe), folder,
                              stack=stack)
        except RunStoppedError as exc:
            raise DemoStoppedError(str(exc), exc.interrupted, folder, done) from exc
        except KeyboardInterrupt as exc:  # a signal while the run folder was written
            name = interrupt_name(exc)
            raise DemoStoppedError(f"interrupted ({name}) while writing {folder}", name,
                                   folder, done) from exc
        done.append(folder)
        parts = [headline(channel, cm) for channel, cm in m["channels"].items()]
        how = "stack" if stack else "in process"
        yield (f"{scenario} ({gains} gains, {how}): " + ", ".join(parts)
               + f"; {m['realtime_factor']:.1f}x real time -> {folder}")


def headline(channel: str, cm: dict) -> str:
    """A channel's part of the demo's summary line, naming the transition measured.

    Parameters
    ----------
    channel : str
        ``"altitude"``, ``"roll"``, ``"pitch"`` or ``"yaw"``.
    cm : dict
        The channel's entry of ``metrics.json`` ``channels``.

    Returns
    -------
    str
        E.g. ``"altitude step +2.5 m at 8 s settles in 1.53 s"``; the tracking RMS when
        nothing settles (no transition, or still outside the band at the end).
    """
    unit = "m" if channel == "altitude" else "deg"
    settle = cm.get("settling_time_s")
    if cm.get("t_step_s") is None or settle is None:
        return f"{channel} tracking RMS {cm['tracking_rms']:.2f} {unit}"
    what = f"{cm['transition']} {cm['step_size']:+.3g} {unit} at {cm['t_step_s']:g} s"
    return f"{channel} {what} settles in {settle:.2f} s"


def open_loop_demo(out_dir: Path, airframe: str = "report", duration_s: float = 6.0) -> Path:
    """Simulate and write ``timeseries.csv`` and ``open_loop.png`` into ``out_dir``."""
    frame = get_airframe(airframe)
    plant = Plant(frame)
    w_hover = frame.hover_rotor_speed_rad_s
    plant.hover(altitude_m=2.0)
    rows = []
    n = round(duration_s / plant.dt_s)
    left = [r.position_frd_m[1] < 0 for r in frame.rotors]
    for k in range(n):
        t = k * plant.dt_s
        if t < 1.0:
            w = [w_hover] * len(left)
        elif t < 2.0:
            w = [1.05 * w_hover] * len(left)
        elif t < 2.1:
            w = [w_hover * (1.02 if is_left else 0.98) for is_left in left]
        elif t < 2.2:
            w = [w_hover * (0.98 if is_left else 1.02) for is_left in left]
        else:
            w = [0.97 * w_hover] * len(left)
        plant.step(plant.dt_s, rotor_speed_commands=w)
        if k % 10 == 0:
            roll, pitch, yaw = plant.euler_rad
            pos = plant.position_ned_m
            rows.append((plant.time_s, pos[0], pos[1], -pos[2], roll, pitch, yaw))
    out_dir.mkdir(parents=True, exist_ok=True)
    with (out_dir / "timeseries.csv").open("w", newline="") as fh:
        writer = csv.writer(fh)
        writer.writerow(["time_s", "north_m", "east_m", "altitude_m", "roll_rad", "pitch_rad",
                         "yaw_rad"])
        writer.writerows(rows)
    _plot(rows, out_dir / "open_loop.png", frame.name)
    return out_dir


def _plot(rows, path: Path, name: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    data = np.array(rows)
    fig, axes = plt.subplots(3, 1, figsize=(8, 8), sharex=True)
    axes[0].plot(data[:, 0], data[:, 3])
    axes[0].set_ylabel("altitude [m]")
    axes[1].plot(data[:, 0], data[:, 1], label="north")
    axes[1].plot(data[:, 0], data[:, 2], label="east")
    axes[1].set_ylabel("position [m]")
    axes[1].legend()
    axes[2].plot(data[:, 0], np.degrees(data[:, 4]), label="roll")
    axes[2].plot(data[:, 0], np.degrees(data[:, 5]), label="pitch")
    axes[2].set_ylabel("angle [deg]")
    axes[2].set_xlabel("time [s]")
    axes[2].legend()
    fig.suptitle(f"open-loop plant, airframe '{name}'")
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)
