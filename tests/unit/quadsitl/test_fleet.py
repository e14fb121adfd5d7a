"""The plan of ``quadsitl up --vehicles N``: spawn grid and spawn files (bad input: one
line naming the file and the place), per-vehicle configurations with PX4's offsets, and
the plant's home moved to each spawn point."""

from __future__ import annotations

import math

import pytest

from quadbase.geo import PX4_HOME, LocalProjection
from quadsitl.cli import build_parser, up_config
from quadsitl.fleet import (
    Spawn,
    SpawnError,
    fleet_configs,
    load_spawn_file,
    spawn_grid,
    spawn_home,
)
from quadsitl.fleet_command import fleet_plan
from quadsitl.stack import Stack, StackConfig


def _up(*argv: str):
    args = build_parser().parse_args(["up", *argv])
    return args, up_config(args)


# The grid -------------------------------------------------------------------------------
@pytest.mark.parametrize("n", [1, 2, 3, 4, 5, 9, 10])
def test_grid_points_are_distinct_and_at_least_the_spacing_apart(n):
    points = spawn_grid(n, 3.0)
    assert len(points) == n and points[0] == Spawn(0.0, 0.0)
    gaps = [math.dist((a.north_m, a.east_m), (b.north_m, b.east_m))
            for i, a in enumerate(points) for b in points[i + 1:]]
    assert all(g >= 3.0 - 1e-9 for g in gaps)
    side = math.isqrt(n - 1) + 1  # a square-ish block, not a line
    assert max(max(p.north_m, p.east_m) for p in points) <= 3.0 * (side - 1)


@pytest.mark.parametrize("n, spacing", [(0, 3.0), (2, 0.0), (2, -1.0), (2, math.nan)])
def test_grid_refuses_bad_arguments(n, spacing):
    with pytest.raises(ValueError):
        spawn_grid(n, spacing)


def test_spawn_home_lies_at_the_offset_from_px4s_home():
    lat, lon, alt = spawn_home(Spawn(north_m=4.0, east_m=-3.0))
    n, e, d = LocalProjection(*PX4_HOME).to_ned(lat, lon, alt)
    assert (n, e, d) == pytest.approx((4.0, -3.0, 0.0), abs=1e-6)


# Spawn files ------------------------------------------------------------------------------
def test_csv_with_header_comments_and_blank_lines(tmp_path):
    f = tmp_path / "spawn.csv"
    f.write_text("north_m,east_m\n# the first\n0,0\n\n5.5, -2\n")
    assert load_spawn_file(f) == [Spawn(0.0, 0.0), Spawn(5.5, -2.0)]


def test_toml_of_vehicle_tables(tmp_path):
    f = tmp_path / "spawn.toml"
    f.write_text("[[vehicle]]\nnorth_m = 1\neast_m = 2.5\n\n[[vehicle]]\nnorth_m = -4.0\n"
                 "east_m = 0\n")
    assert load_spawn_file(f) == [Spawn(1.0, 2.5), Spawn(-4.0, 0.0)]


@pytest.mark.parametrize("name, text, match", [
    ("a.csv", "", "no positions"),
    ("a.csv", "north_m,east_m\n", "no positions"),
    ("a.csv", "1,2,3\n", "line 1: expected north_m,east_m, got 3"),
    ("a.csv", "0,0\n1,x\n", "line 2: east_m is not a number"),
    ("a.csv", "nan,0\n", "line 1: north_m 'nan' must be finite"),
    ("a.csv", "0,20000\n", "within 10000 m"),
    ("a.toml", "[[vehicle]]\nnorth_m = 1\n", "vehicle 1: east_m missing"),
    ("a.toml", "[[vehicle]]\nnorth_m = 1\neast_m = 0\nup_m = 3\n", "unknown key 'up_m'"),
    ("a.toml", "vehicles = 3\n", "unknown key 'vehicles'"),
    ("a.toml", "[[vehicle]]\nnorth_m = 'x'\neast_m = 0\n", "north_m is not a number"),
    ("a.toml", "[[vehicle]]\nnorth_m = true\neast_m = 0\n", "north_m is not a number"),
    ("a.toml", "[[vehicle]\n", "not TOML"),
    ("a.toml", "vehicle = [1, 2]\n", "array of tables"),
])
def test_bad_spawn_files_are_one_line_errors_naming_the_file(tmp_path, name, text, match):
    f = tmp_path / name
    f.write_text(text)
    with pytest.raises(SpawnError, match=match) as exc:
        load_spawn_file(f)
    assert str(f) in str(exc.value) and "\n" not in str(exc.value)


def test_a_missing_spawn_file_is_named(tmp_path):
    with pytest.raises(SpawnError, match="cannot read"):
        load_spawn_file(tmp_path / "none.csv")


# Configurations ---------------------------------------------------------------------------
def test_plain_up_and_one_vehicle_are_the_single_stack():
    for argv in ([], ["--vehicles", "1"]):
        args, cfg = _up(*argv)
        assert fleet_plan(args, cfg) is None


def test_each_vehicle_gets_px4s_offsets_from_the_base_ports():
    args, cfg = _up("--vehicles", "3", "--sim-port", "20000", "--gcs-bind-port", "21000",
                    "--gcs-port", "22000", "--api-bind-port", "23000", "--api-port", "24000",
                    "--seed", "5")
    plan = fleet_plan(args, cfg)
    assert [(c.sysid, c.seed, c.sim_port, c.gcs_bind_port, c.gcs_port, c.api_bind_port,
             c.api_port) for c in plan] == [
        (1 + i, 5 + i, 20000 + i, 21000 + i, 22000, 23000 + i, 24000 + i) for i in range(3)]


def test_default_fleet_uses_px4s_ports():
    plan = fleet_plan(*_up("--vehicles", "2"))
    assert [(c.sim_port, c.gcs_bind_port, c.gcs_port, c.api_port) for c in plan] == [
        (4560, 18570, 14550, 14540), (4561, 18571, 14550, 14541)]


def test_each_plant_starts_at_its_grid_point():
    plan = fleet_plan(*_up("--vehicles", "4", "--spacing", "5"))
    proj = LocalProjection(*PX4_HOME)
    at = [(0.0, 0.0) if c.home is None else proj.to_ned(*c.home)[:2] for c in plan]
    assert at == [pytest.approx(p, abs=1e-6) for p in [(0, 0), (0, 5), (5, 0), (5, 5)]]
    assert plan[0].home is None  # vehicle 0 at home: the plant's default site


def test_the_plant_is_told_its_home():
    (_, cfg) = fleet_configs(StackConfig(), [Spawn(), Spawn(0.0, 3.0)])
    sim = Stack(cfg)._commands()["sim"]
    lat, lon, alt = (float(v) for v in sim[sim.index("--home") + 1].split(","))
    assert (lat, lon, alt) == pytest.approx(spawn_home(Spawn(0.0, 3.0)), abs=1e-12)


def test_a_spawn_file_sets_the_count_and_must_agree_with_vehicles(tmp_path):
    f = tmp_path / "s.csv"
    f.write_text("0,0\n0,4\n8,0\n")
    assert len(fleet_plan(*_up("--spawn", str(f)))) == 3
    with pytest.raises(ValueError, match="--vehicles 2, but the spawn file"):
        fleet_plan(*_up("--spawn", str(f), "--vehicles", "2"))


def test_base_ports_too_close_together_are_refused():
    with pytest.raises(ValueError, match="UDP port 4562 would be both"):
        fleet_plan(*_up("--vehicles", "3", "--gcs-bind-port", "4562"))


def test_too_many_vehicles_for_the_system_ids_are_refused():
    with pytest.raises(ValueError, match="system id 256"):
        fleet_plan(*_up("--vehicles", "6", "--sysid", "251"))


def test_each_vehicle_records_its_own_tlog(tmp_path):
    plan = fleet_plan(*_up("--vehicles", "2", "--tlog", str(tmp_path / "up.tlog")))
    assert [c.tlog for c in plan] == [tmp_path / "up-1.tlog", tmp_path / "up-2.tlog"]


def test_bad_spawn_file_is_exit_2_before_anything_starts(tmp_path, capsys):
    from quadsitl.cli import main

    f = tmp_path / "bad.csv"
    f.write_text("0,zero\n")
    assert main(["up", "--spawn", str(f)]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("quadsitl: error: spawn file") and len(err.splitlines()) == 1


def test_bound_to_every_interface_the_fc_reaches_its_plant_on_loopback():
    """The plant answers from the address it was sent to: an FC told 0.0.0.0 would drop
    every answer as a stranger's (the container setup, --bind 0.0.0.0)."""
    fc = Stack(StackConfig(bind_host="0.0.0.0", sim_port=4561))._commands()["fc"]
    assert fc[fc.index("--sim") + 1] == "127.0.0.1:4561"
    assert fc[fc.index("--gcs-bind") + 1] == "0.0.0.0:18570"
