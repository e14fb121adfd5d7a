"""Plant benchmark: microseconds per 1 kHz physics step, and RotorPy on the same frame.

    python bench/plant.py [--airframe report] [--steps 20000] [--repeats 7]

Prints the median (and the best) over batches of the cost of one ``Plant.step`` (RK4,
motors, battery) for the airframe with wind and ground effect off, the same with the
rotor aerodynamics option on (hub forces, flapping, translational lift), the cost with
sensors, Dryden wind and ground effect on, and, when RotorPy is installed
(``pip install '.[bench]'``), RotorPy's ``Multirotor.step`` on the same airframe in the
same run, with the ratio.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from simulator.airframe import get_airframe  # noqa: E402
from simulator.build import build_plant  # noqa: E402
from simulator.environment import WindParams  # noqa: E402
from simulator.plant import Plant  # noqa: E402


def _median_step_us(plant: Plant, steps: int, repeats: int, sensors: bool):
    dt = 0.001
    w = plant.airframe.hover_rotor_speed_rad_s
    commands = [0.72, 0.73, 0.71, 0.72]
    plant.hover(altitude_m=100.0)  # far from the ground: every step is a flying one
    samples = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        for k in range(steps):
            if k % 4 == 0:  # a 250 Hz controller's new command
                plant.step(dt, esc_commands=commands)
            else:
                plant.step(dt)
            if sensors:
                plant.read_sensors(dt)
        samples.append((time.perf_counter() - t0) / steps * 1e6)
        plant.reset(position_ned_m=(0, 0, -100.0), rotor_speeds_rad_s=[w] * plant.n_rotors)
    return statistics.median(samples), min(samples)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--airframe", default="report")
    parser.add_argument("--steps", type=int, default=20000)
    parser.add_argument("--repeats", type=int, default=7)
    args = parser.parse_args(argv)
    frame = get_airframe(args.airframe)

    base = build_plant(frame, physics_rate_hz=1000.0)  # its sensors are not read
    us_base, best_base = _median_step_us(base, args.steps, args.repeats, sensors=False)
    aero = build_plant(frame, physics_rate_hz=1000.0, aerodynamics=True)
    us_aero, best_aero = _median_step_us(aero, args.steps, args.repeats, sensors=False)
    full = build_plant(
        frame, physics_rate_hz=1000.0, ground_effect=True,
        wind=WindParams(mean_wind_ned_m_s=(3.0, 1.0, 0.0), turbulence="moderate"))
    us_full, best_full = _median_step_us(full, args.steps, args.repeats, sensors=True)

    print(f"airframe: {frame.name} ({frame.frame} frame), physics 1 kHz, RK4")
    print(f"plant step, wind and ground effect off:           {us_base:7.2f} us"
          f" (best batch {best_base:.2f})")
    print(f"plant step, rotor aerodynamics on (--aero):      {us_aero:7.2f} us"
          f" (best batch {best_aero:.2f})")
    print(f"plant step + sensors, Dryden wind, ground effect: {us_full:7.2f} us"
          f" (best batch {best_full:.2f})")
    print(f"real-time factor of the bare plant at 1 kHz:      {1e3 / us_base:7.1f} x")
    try:
        from rotorpy_ref import have_rotorpy, rotorpy_params_from_airframe, time_rotorpy_step
        compare = have_rotorpy()
    except ImportError:  # pragma: no cover
        compare = False
    if compare:
        us_rotorpy = time_rotorpy_step(rotorpy_params_from_airframe(frame), dt_s=0.001)
        print(f"RotorPy Multirotor.step, same airframe:           {us_rotorpy:7.2f} us")
        print(f"ratio RotorPy / plant:                            {us_rotorpy / us_base:7.1f} x")
    else:
        print("RotorPy not installed (pip install '.[bench]'): no comparison")
    return 0


if __name__ == "__main__":
    sys.exit(main())
