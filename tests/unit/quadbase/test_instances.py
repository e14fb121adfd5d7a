"""PX4's multi-instance SITL arithmetic (quadbase.instances) and the --instance option of
both process shells: instance I has system id I + 1, plant 4560 + I, FC sockets
18570 + I and 14580 + I, API telemetry to 14540 + I and GCS telemetry to 14550."""

from __future__ import annotations

import pytest

from firmware_py.fc_args import build_parser as fc_parser
from quadbase.instances import BasePorts, instance_ports
from simulator.__main__ import build_parser as sim_parser


@pytest.mark.parametrize("instance", [0, 1, 7, 254])
def test_instance_i_has_px4s_ports_and_system_id(instance):
    q = instance_ports(instance)
    assert (q.sysid, q.seed) == (instance + 1, instance + 1)
    assert (q.sim_port, q.gcs_bind_port, q.api_bind_port, q.api_port) == (
        4560 + instance, 18570 + instance, 14580 + instance, 14540 + instance)
    assert q.gcs_port == 14550  # shared: one QGroundControl sees every vehicle


def test_ports_are_offset_from_given_bases():
    q = instance_ports(2, BasePorts(sim_port=20000, gcs_bind_port=21000, gcs_port=22000,
                                    api_bind_port=23000, api_port=24000, sysid=10, seed=5))
    assert (q.sysid, q.seed, q.sim_port, q.gcs_bind_port, q.gcs_port, q.api_bind_port,
            q.api_port) == (12, 7, 20002, 21002, 22000, 23002, 24002)


@pytest.mark.parametrize("instance, base, match", [
    (-1, BasePorts(), "instance"), (255, BasePorts(), "system id 256"),
    (1.0, BasePorts(), "instance"), (True, BasePorts(), "instance"),
    (1, BasePorts(api_port=65535), "api_port 65536"),
])
def test_impossible_instances_are_refused_by_name(instance, base, match):
    with pytest.raises(ValueError, match=match):
        instance_ports(instance, base)


def test_fc_instance_zero_is_the_single_vehicle():
    assert vars(fc_parser().parse_args([])) == vars(fc_parser().parse_args(["--instance", "0"]))
    a = fc_parser().parse_args([])
    assert (a.sim, a.gcs_bind, a.gcs, a.api_bind, a.api, a.sysid) == (
        ("127.0.0.1", 4560), ("127.0.0.1", 18570), ("127.0.0.1", 14550),
        ("127.0.0.1", 14580), ("127.0.0.1", 14540), 1)


def test_fc_instance_offsets_every_port_but_the_gcs_one():
    a = fc_parser().parse_args(["--instance", "2"])
    assert (a.sim, a.gcs_bind, a.gcs, a.api_bind, a.api, a.sysid) == (
        ("127.0.0.1", 4562), ("127.0.0.1", 18572), ("127.0.0.1", 14550),
        ("127.0.0.1", 14582), ("127.0.0.1", 14542), 3)


def test_fc_explicit_options_win_over_the_instance():
    a = fc_parser().parse_args(["--instance", "2", "--sysid", "9", "--sim", "10.0.0.2:4600",
                                "--api", ":5000"])
    assert (a.sysid, a.sim, a.api, a.gcs_bind) == (9, ("10.0.0.2", 4600), ("127.0.0.1", 5000),
                                                   ("127.0.0.1", 18572))


def test_plant_instance_offsets_port_and_seed_unless_given():
    assert (sim_parser().parse_args([]).port, sim_parser().parse_args([]).seed) == (4560, 1)
    a = sim_parser().parse_args(["--instance", "3"])
    assert (a.port, a.seed) == (4563, 4)
    a = sim_parser().parse_args(["--instance", "3", "--seed", "0", "--port", "5000"])
    assert (a.port, a.seed) == (5000, 0)


@pytest.mark.parametrize("parser", [fc_parser, sim_parser], ids=["quad-fc", "quad-sim"])
@pytest.mark.parametrize("value", ["-1", "255", "two"])
def test_bad_instance_is_a_one_line_usage_error(parser, value, capsys):
    with pytest.raises(SystemExit) as exc:
        parser().parse_args(["--instance", value])
    assert exc.value.code == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "--instance" in err
