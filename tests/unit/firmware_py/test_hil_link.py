"""The flight controller's HIL codec against pymavlink: what we decode is what pymavlink
decodes, what we frame is what pymavlink packs, and bad datagrams are dropped and
counted, never raised."""

from __future__ import annotations

import math
import random

import pytest
from pymavlink.dialects.v20 import common as mavlink

from firmware_py.hil_link import HilLink, battery_reading, decode_frames

U16 = 0xFFFF


def packer(sysid: int = 1, compid: int = 200, seq: int = 0) -> mavlink.MAVLink:
    mav = mavlink.MAVLink(None, srcSystem=sysid, srcComponent=compid)
    mav.seq = seq
    return mav


def pack(msg, mav=None) -> bytes:
    mav = mav or packer()
    data = msg.pack(mav)
    mav.seq = (mav.seq + 1) & 0xFF
    return data


SENSOR = mavlink.MAVLink_hil_sensor_message(
    123_456_789, 0.25, -0.5, -9.80665, 0.01, -0.02, 0.03, 0.21, 0.02, 0.43, 955.25, 0.0,
    488.5, 11.75, 0x1FFF, 0)
SENSOR_ZERO = mavlink.MAVLink_hil_sensor_message(0, *([0.0] * 13), 0, 0)  # 1-byte payload
GPS = mavlink.MAVLink_hil_gps_message(
    4000, 3, 473_977_420, 85_455_940, 488_000, 30, 50, 123, -45, 67, 8, 9000, 10, 0, 0)
TRUTH = mavlink.MAVLink_hil_state_quaternion_message(
    8000, [0.9, 0.1, -0.2, 0.3], 0.1, 0.2, -0.3, 473_977_421, 85_455_941, 490_000, 12, -34,
    56, 700, 800, 10, -20, -1000)
BATTERY = mavlink.MAVLink_battery_status_message(
    0, 1, 1, 32767, [4100, 4100, 4100] + [U16] * 7, 850, 120, 5000, 93, 0, 1, [0] * 4, 0, 0)


def as_fields(msg) -> dict:
    """A message's fields by name, arrays as lists (pymavlink or our record)."""
    return {name: list(getattr(msg, name)) if isinstance(getattr(msg, name), (list, tuple))
            else getattr(msg, name) for name in msg.fieldnames}


@pytest.mark.parametrize("msg", [SENSOR, SENSOR_ZERO, GPS, TRUTH, BATTERY],
                         ids=["sensor", "sensor-all-zero", "gps", "truth", "battery"])
def test_hot_messages_decode_to_what_pymavlink_decodes(msg):
    data = pack(msg)
    ref = mavlink.MAVLink(None).parse_buffer(data)[0]
    ours = decode_frames(data)
    assert ours is not None and len(ours) == 1
    got = ours[0]
    assert got.get_msgId() == ref.get_msgId() and got.get_type() == ref.get_type()
    assert {n: getattr(got, n) if not isinstance(getattr(got, n), tuple)
            else list(getattr(got, n)) for n in ref.fieldnames} == as_fields(ref)


def test_an_all_zero_payload_is_trimmed_to_one_byte_and_padded_back():
    data = pack(SENSOR_ZERO)
    assert data[1] == 1  # MAVLink 2 trims the trailing zeros
    (got,) = decode_frames(data)
    assert got.time_usec == 0 and got.zacc == 0.0 and got.fields_updated == 0


def test_a_datagram_of_several_frames_decodes_in_order():
    mav = packer()
    data = pack(GPS, mav) + pack(TRUTH, mav) + pack(BATTERY, mav) + pack(SENSOR, mav)
    assert [m.get_type() for m in decode_frames(data)] == [
        "HIL_GPS", "HIL_STATE_QUATERNION", "BATTERY_STATUS", "HIL_SENSOR"]


def test_floats_come_out_as_the_float32_on_the_wire():
    (got,) = decode_frames(pack(SENSOR))
    assert got.xacc == 0.25 and got.zacc != -9.80665
    assert got.zacc == pytest.approx(-9.80665, rel=1e-7)


def corrupt(data: bytes, index: int) -> bytes:
    b = bytearray(data)
    b[index] ^= 0x5A
    return bytes(b)


@pytest.mark.parametrize("case", [
    "payload-bit", "crc-byte", "length-byte", "truncated", "trailing-byte", "empty"])
def test_frames_that_cannot_be_checked_are_not_decoded_fast(case):
    good = pack(SENSOR)
    data = {"payload-bit": corrupt(good, 15), "crc-byte": corrupt(good, len(good) - 1),
            "length-byte": corrupt(good, 1), "truncated": good[:-3],
            "trailing-byte": good + b"\x00", "empty": b""}[case]
    assert decode_frames(data) is None


def test_other_messages_mavlink1_and_signed_frames_go_to_pymavlink():
    heartbeat = pack(mavlink.MAVLink_heartbeat_message(2, 12, 0, 0, 4, 3))
    v1 = mavlink.MAVLink(None, srcSystem=1, srcComponent=200)
    v1.WIRE_PROTOCOL_VERSION = "1.0"
    sensor_v1 = SENSOR.pack(v1, force_mavlink1=True)
    signed = bytearray(pack(SENSOR))
    signed[2] = mavlink.MAVLINK_IFLAG_SIGNED
    for data in (heartbeat, sensor_v1, bytes(signed), pack(SENSOR) + heartbeat):
        assert decode_frames(data) is None
    link = HilLink()
    assert [m.get_type() for m in link.parse(heartbeat)] == ["HEARTBEAT"]
    assert [m.get_type() for m in link.parse(sensor_v1)] == ["HIL_SENSOR"]
    assert link.counters.fast_decoded == 0 and link.counters.malformed == 0


def test_a_bad_checksum_is_dropped_and_counted():
    link = HilLink()
    assert link.parse(corrupt(pack(SENSOR), 20)) == []
    assert link.counters.malformed == 1
    assert [m.get_type() for m in link.parse(pack(SENSOR))] == ["HIL_SENSOR"]
    assert link.counters.fast_decoded == 1


def test_a_truncated_datagram_never_joins_the_next_one():
    link = HilLink()
    good = pack(SENSOR)
    assert link.parse(good[:30]) == []
    assert link.counters.malformed == 1
    (m,) = link.parse(good)
    assert m.time_usec == SENSOR.time_usec


def test_garbage_never_raises_out_of_the_link():
    rng = random.Random(7)
    link = HilLink()
    mav = packer()
    good = pack(TRUTH, mav) + pack(SENSOR, mav)
    for _ in range(3000):
        if rng.random() < 0.5:
            data = bytes(rng.randrange(256) for _ in range(rng.randrange(0, 200)))
        else:
            data = bytearray(good[:rng.randrange(1, len(good) + 1)])
            for _ in range(rng.randrange(1, 4)):
                data[rng.randrange(len(data))] = rng.randrange(256)
            data = bytes(data)
        for m in link.parse(data):
            assert m.get_type() != "BAD_DATA"
    assert link.counters.malformed > 0


@pytest.mark.parametrize("seq", [0, 17, 255])
@pytest.mark.parametrize("commands,armed", [
    ((0.5, 0.6, 0.7, 0.8), True), ((0.0, 0.0, 0.0, 0.0), False), ((1.0,) * 8, True)])
def test_actuator_frame_is_byte_identical_to_pymavlink(seq, commands, armed):
    fast, slow = HilLink(sysid=3, compid=1), HilLink(sysid=3, compid=1, fast_codec=False)
    fast.mav.seq = slow.mav.seq = seq
    for t in (4000, 8000):  # two in a row: the sequence number advances alike
        ours = fast.actuator_controls(t, commands, armed)
        assert ours == slow.actuator_controls(t, commands, armed)
    ref = mavlink.MAVLink(None).parse_buffer(ours)[0]
    assert ref.get_type() == "HIL_ACTUATOR_CONTROLS" and ref.get_seq() == (seq + 1) & 0xFF
    assert list(ref.controls) == pytest.approx(list(commands) + [0.0] * (16 - len(commands)))
    assert ref.mode == (mavlink.MAV_MODE_FLAG_SAFETY_ARMED if armed else 0)
    assert ref.flags == 1 and ref.time_usec == 8000


def test_fast_and_pymavlink_frames_share_one_sequence():
    link = HilLink()
    hb = link.heartbeat(armed=False)
    act = link.actuator_controls(4000, (0.1,) * 4, False)
    hb2 = link.heartbeat(armed=False)
    seqs = [mavlink.MAVLink(None).parse_buffer(d)[0].get_seq() for d in (hb, act, hb2)]
    assert seqs == [0, 1, 2]


def test_battery_status_reads_as_pack_voltage_current_and_charge():
    r = battery_reading(decode_frames(pack(BATTERY))[0])
    assert r.voltage_v == pytest.approx(12.3)
    assert r.current_a == pytest.approx(8.5)
    assert r.remaining == pytest.approx(0.93)


def test_battery_cells_beyond_ten_and_unknown_fields():
    msg = mavlink.MAVLink_battery_status_message(
        0, 1, 1, 32767, [3700] * 10, -1, -1, -1, -1, 0, 0, [3700, 3700, 0, 0], 0, 0)
    r = battery_reading(decode_frames(pack(msg))[0])
    assert r.voltage_v == pytest.approx(12 * 3.7)
    assert r.current_a is None and r.remaining is None


def test_a_battery_status_with_nothing_known_is_refused():
    msg = mavlink.MAVLink_battery_status_message(
        0, 1, 1, 32767, [U16] * 10, -1, -1, -1, -1, 0, 0, [0] * 4, 0, 0)
    link = HilLink()
    (m,) = link.parse(pack(msg))
    assert link.battery(m) is None
    assert link.counters.malformed == 1 and link.counters.battery_received == 1
    with pytest.raises(ValueError, match="no voltage"):
        battery_reading(m)


def test_decoded_records_are_plain_named_tuples_with_mavlink_names():
    (m,) = decode_frames(pack(TRUTH))
    assert m.attitude_quaternion == pytest.approx((0.9, 0.1, -0.2, 0.3))
    assert math.isclose(m.rollspeed, 0.1, rel_tol=1e-7) and m.zacc == -1000
    assert m.lat == 473_977_421 and m.vy == -34


# The process's side of the link: plant watch, strangers, forwarded failures ----------
from firmware_py.fc_args import build_parser  # noqa: E402
from firmware_py.fc_process import FcProcess  # noqa: E402
from firmware_py.fc_sim_link import PlantWatch  # noqa: E402


def test_plant_watch_reports_loss_then_cut_once_each_and_the_return():
    w = PlantWatch(timeout_s=0.5, cut_s=2.0)
    assert w.check(100.0) is None  # nothing heard yet: nothing to lose
    assert w.sample(10.0, 4000) is None
    assert w.check(10.49) is None
    assert w.check(10.5) == "lost"
    assert w.check(11.0) is None  # once per episode
    assert w.check(12.0) == "cut"
    assert w.check(13.0) is None
    assert w.sample(13.0, 8000) == "back"
    assert (w.lost, w.cut, w.losses) == (False, False, 1)


def test_plant_watch_tells_a_restarted_plant_by_its_time_going_back():
    w = PlantWatch(timeout_s=0.5, cut_s=2.0)
    w.sample(1.0, 9_000_000)
    w.check(4.0)
    assert w.sample(4.1, 0) == "restarted"
    assert w.restarts == 1
    assert w.sample(4.104, 4000) is None


@pytest.fixture
def fc_process():
    args = build_parser().parse_args([
        "--sim", "127.0.0.1:9", "--gcs-bind", "127.0.0.1:0", "--api-bind", "127.0.0.1:0",
        "--gcs", "127.0.0.1:9", "--api", "127.0.0.1:9"])
    sent: list[bytes] = []
    proc = FcProcess(args, send_sim=sent.append)  # what would go to the simulator
    yield proc, sent
    for sock in proc.sockets.values():
        sock.close()


def _sensor_datagram(time_usec: int) -> bytes:
    return pack(mavlink.MAVLink_hil_sensor_message(
        time_usec, 0.0, 0.0, -9.80665, 0.0, 0.0, 0.0, 0.2, 0.0, 0.4, 955.0, 0.0, 488.0,
        12.0, 0x1FFF, 0))


def test_hil_data_from_anyone_but_the_simulator_is_dropped_unread(fc_process):
    proc, sent = fc_process
    data = _sensor_datagram(4000)
    proc.sim.receive(data, len(data), ("127.0.0.1", 5555))
    assert proc.sim.strangers == 1 and proc.hil.counters.sensor_received == 0 and not sent
    proc.sim.receive(data, len(data), proc.sim.sim_addr)
    assert proc.hil.counters.sensor_received == 1
    assert len(sent) == 1  # answered with HIL_ACTUATOR_CONTROLS
    msgs = mavlink.MAVLink(None).parse_buffer(sent[0])
    assert msgs[0].get_type() == "HIL_ACTUATOR_CONTROLS" and msgs[0].time_usec == 4000


def test_a_forwarded_failure_relays_the_simulators_ack_and_text(fc_process):
    proc, sent = fc_process
    data = _sensor_datagram(4000)
    proc.sim.receive(data, len(data), proc.sim.sim_addr)
    sent.clear()
    results = []
    proc.sim.inject_failure((101, 1, 2, 0, 0, 0, 0), lambda r, t: results.append((r, t)))
    cmd = mavlink.MAVLink(None).parse_buffer(sent[0])[0]
    assert (cmd.get_type(), cmd.command, cmd.param1, cmd.param2, cmd.param3) == (
        "COMMAND_LONG", 420, 101, 1, 2)
    sim = packer(1, 200)
    text = "Fault injected: motor index=1 efficiency=0.0 and a long tail"
    reply = b"".join(pack(mavlink.MAVLink_statustext_message(6, text[i:i + 50].encode(), 7,
                                                             k), sim)
                     for k, i in enumerate(range(0, len(text), 50)))
    reply += pack(mavlink.MAVLink_command_ack_message(420, 0, 0, 0, 1, 1), sim)
    proc.sim.receive(reply, len(reply), proc.sim.sim_addr)
    assert results == [(0, text)]


def test_a_forwarded_failure_without_an_answer_fails_and_none_while_lost(fc_process):
    proc, _ = fc_process
    results = []
    proc.sim.inject_failure((101, 1, 1, 0, 0, 0, 0), lambda r, t: results.append((r, t)))
    assert results == [(1, "simulator not connected")]  # nothing heard from it yet
    data = _sensor_datagram(4000)
    proc.sim.receive(data, len(data), proc.sim.sim_addr)
    proc.sim.inject_failure((101, 1, 1, 0, 0, 0, 0), lambda r, t: results.append((r, t)))
    proc.housekeeping(proc.sim.ack_deadline_s + 0.01)
    assert results[-1] == (4, "simulator silent for 1 s")
    with pytest.raises(ValueError, match="7 values"):
        proc.sim.inject_failure((101, 1), lambda r, t: None)


def test_a_lost_plant_is_announced_on_every_gcs_link(fc_process):
    proc, _ = fc_process
    data = _sensor_datagram(4000)
    proc.sim.receive(data, len(data), proc.sim.sim_addr)
    queued = []
    for link in proc.links.values():
        link.statustext = lambda sev, text, tap=True, q=queued: q.append((sev, text))
    t0 = proc.sim.plant_watch.last_s
    proc.housekeeping(t0 + 0.6)
    proc.housekeeping(t0 + 2.1)
    assert queued.count((2, "Simulator lost: no sensor data for 0.5 s")) == 2
    assert queued.count((2, "Failsafe: no sensor data for 2 s")) == 2  # was not armed
