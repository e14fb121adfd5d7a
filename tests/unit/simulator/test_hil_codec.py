"""The plant's hand-framed HIL messages against pymavlink: byte-identical frames that
pymavlink parses back to the same fields, and the server's reply timing book-keeping."""

from __future__ import annotations

import pytest
from pymavlink.dialects.v20 import common as mavlink

from quadbase.geo import PX4_HOME, LocalProjection
from quadbase.hil_messages import HilGps
from quadbase.mavlink_frame import frame_v2
from simulator.airframe import BatterySpec
from simulator.battery import BatteryState
from simulator.hil_config import JITTER_BINS, ServerConfig, ServerStats, _percentile_us
from simulator.hil_fields import battery_status, hil_state_quaternion_fields
from simulator.hil_server import pack_battery_status, pack_hil_gps

GPS = HilGps(time_usec=4000, fix_type=3, lat=473_977_420, lon=85_455_940, alt=488_000,
             eph=30, epv=50, vel=123, vn=-45, ve=67, vd=8, cog=9000, satellites_visible=10)
GPS_ZERO = HilGps(0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0)


def reference(seq: int) -> mavlink.MAVLink:
    mav = mavlink.MAVLink(None, srcSystem=1, srcComponent=200)
    mav.seq = seq
    return mav


@pytest.mark.parametrize("seq", [0, 200, 255])
@pytest.mark.parametrize("g", [GPS, GPS_ZERO], ids=["gps", "gps-all-zero"])
def test_hil_gps_frame_is_byte_identical_to_pymavlink(seq, g):
    cls = mavlink.MAVLink_hil_gps_message
    expected = reference(seq).hil_gps_encode(
        g.time_usec, g.fix_type, g.lat, g.lon, g.alt, g.eph, g.epv, g.vel, g.vn, g.ve, g.vd,
        g.cog, g.satellites_visible, g.id, g.yaw).pack(reference(seq))
    ours = frame_v2(cls.id, cls.crc_extra, pack_hil_gps(g), seq, 1, 200)
    assert ours == expected
    back = mavlink.MAVLink(None).parse_buffer(ours)[0]
    assert (back.lat, back.vn, back.cog, back.fix_type) == (g.lat, g.vn, g.cog, g.fix_type)


@pytest.mark.parametrize("state", [
    (0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0),
    (12.0, -3.5, -40.0, 1.5, -0.25, 2.0, 0.9, 0.1, -0.2, 0.37, 0.4, -0.5, 0.6),
])
def test_ground_truth_frame_is_byte_identical_to_pymavlink(state):
    proj = LocalProjection(*PX4_HOME)
    f = hil_state_quaternion_fields(8000, state, (0.1, -0.2, -9.7), proj, (2.0, 1.0, 0.0))
    cls = mavlink.MAVLink_hil_state_quaternion_message
    mav = reference(9)
    expected = mav.hil_state_quaternion_encode(f[0], f[1:5], *f[5:]).pack(mav)
    ours = frame_v2(cls.id, cls.crc_extra, cls.unpacker.pack(*f), 9, 1, 200)
    assert ours == expected
    back = mavlink.MAVLink(None).parse_buffer(ours)[0]
    assert back.time_usec == 8000 and back.zacc == f[-1]
    assert list(back.attitude_quaternion) == pytest.approx(list(state[6:10]), abs=1e-7)


SPEC = BatterySpec(cells=3, capacity_mah=2200.0, internal_resistance_ohm=0.05)


@pytest.mark.parametrize("reading", [
    BatteryState(voltage_v=12.6, current_a=0.0, state_of_charge=1.0, consumed_mah=0.0),
    BatteryState(voltage_v=11.41, current_a=9.87, state_of_charge=0.52, consumed_mah=1056.0),
])
def test_battery_status_frame_is_byte_identical_to_pymavlink(reading):
    b = battery_status(reading, SPEC)
    cls = mavlink.MAVLink_battery_status_message
    mav = reference(3)
    expected = mav.battery_status_encode(*b).pack(mav)
    ours = frame_v2(cls.id, cls.crc_extra, pack_battery_status(b), 3, 1, 200)
    assert ours == expected
    back = mavlink.MAVLink(None).parse_buffer(ours)[0]
    assert sum(v for v in back.voltages if v != 0xFFFF) == pytest.approx(
        1000 * reading.voltage_v, abs=2)
    assert back.current_battery == round(100 * reading.current_a)


def test_battery_status_in_mavlink_units():
    half = BatteryState(voltage_v=11.25, current_a=10.0, state_of_charge=0.5,
                        consumed_mah=1100.0)
    b = battery_status(half, SPEC)
    assert b.voltages == (3750, 3750, 3750) + (0xFFFF,) * 7 and b.voltages_ext == (0,) * 4
    assert (b.current_battery, b.current_consumed, b.battery_remaining) == (1000, 1100, 50)
    # Half the charge at the mean open-circuit voltage of that half: 3 x (4.2 + 3.75) / 2 V
    # x 1.1 Ah x 3600 s/h = 47 223 J, in hJ.
    assert b.energy_consumed == round(3 * (4.2 + 3.75) / 2 * 1.1 * 3600 / 100)
    assert b.temperature == 32767 and b.charge_state == mavlink.MAV_BATTERY_CHARGE_STATE_OK


@pytest.mark.parametrize("soc,state", [
    (0.16, mavlink.MAV_BATTERY_CHARGE_STATE_OK), (0.10, mavlink.MAV_BATTERY_CHARGE_STATE_LOW),
    (0.06, mavlink.MAV_BATTERY_CHARGE_STATE_CRITICAL),
    (0.0, mavlink.MAV_BATTERY_CHARGE_STATE_EMERGENCY)])
def test_battery_charge_state_at_px4_thresholds(soc, state):
    reading = BatteryState(10.5, 5.0, soc, (1 - soc) * 2200.0)
    assert battery_status(reading, SPEC).charge_state == state


def test_a_pack_of_more_than_14_cells_reports_its_total_in_the_first_cells():
    spec = BatterySpec(cells=18)
    b = battery_status(BatteryState(75.6, 1.0, 1.0, 0.0), spec)
    assert b.voltages[:3] == (65534, 75600 - 65534, 0xFFFF)


def test_latency_percentiles_share_the_jitter_histogram():
    stats = ServerStats()
    for latency_us in [155] * 99 + [20_000]:
        stats.add_latency(latency_us * 1e-6)
    summary = stats.to_dict(lockstep=False)["latency_us"]
    assert summary["samples"] == 100 and summary["p50"] == 160.0
    assert summary["max"] == pytest.approx(20_000.0)
    assert stats.latency_hist[JITTER_BINS] == 1
    assert _percentile_us(stats.latency_hist, 1.0) == 10_000.0


def test_realtime_factor_counts_from_the_first_sample():
    stats = ServerStats(sim_time_s=10.0, wall_time_s=0.5, startup_wait_s=1.5)
    assert stats.to_dict(lockstep=True)["realtime_factor"] == pytest.approx(20.0)


@pytest.mark.parametrize("name", ["battery_rate_hz", "progress_period_s", "busy_poll_s"])
def test_negative_rates_are_refused(name):
    with pytest.raises(ValueError, match=name):
        ServerConfig(**{name: -1.0})


def _datagrams(fast_codec: bool, samples: int = 100) -> list[bytes]:
    """What the server sends for ``samples`` lockstep samples with ground truth on, the
    test playing a flight controller that asks for it and answers every sample."""
    import time

    from simulator.build import build_plant
    from simulator.hil_server import build_server

    sent: list[bytes] = []  # no socket: the datagrams sent are captured
    cfg = ServerConfig(port=0, fast_codec=fast_codec, heartbeat_period_s=3600.0)
    server = build_server(build_plant(), cfg, send=sent.append)
    fc = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)

    def fc_sends(msg) -> None:
        server.handle_datagram(bytes(msg.pack(fc)), ("127.0.0.1", 14997))

    fc_sends(mavlink.MAVLink_heartbeat_message(6, 8, 0, 0, 0, 3))
    # ground truth every sample, as the FC's logger asks
    fc_sends(mavlink.MAVLink_command_long_message(
        1, 200, mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, 0, 115, 0, 0, 0, 0, 0, 0))
    server.start(time.perf_counter())
    for k in range(samples - 1):  # armed, 0.625 (exact in float32) on every motor
        fc_sends(mavlink.MAVLink_hil_actuator_controls_message(
            4000 * k, [0.625] * 4 + [0.0] * 12, 128, 1))
    return sent


def test_each_sample_is_one_datagram_byte_identical_to_pymavlinks_frames():
    fast, slow = _datagrams(True), _datagrams(False)
    assert fast == slow
    parser = mavlink.MAVLink(None)
    kinds = [[m.get_type() for m in parser.parse_buffer(d)] for d in fast]
    # the command's ack, then the first heartbeat (with the first step), not samples
    assert [k for k in kinds if "HIL_SENSOR" not in k] == [["COMMAND_ACK"], ["HEARTBEAT"]]
    kinds = [k for k in kinds if "HIL_SENSOR" in k]
    assert len(kinds) == 100
    assert all(k[-1] == "HIL_SENSOR" and "HIL_STATE_QUATERNION" in k for k in kinds)
    assert sum("BATTERY_STATUS" in k for k in kinds) == 2  # samples 0 and 50: 5 Hz
    assert sum("HIL_GPS" in k for k in kinds) >= 2  # 10 Hz
    seqs = [m.get_seq() for d in fast for m in mavlink.MAVLink(None).parse_buffer(d)]
    assert seqs == [s % 256 for s in range(len(seqs))]  # one sequence over all frames
