"""MAVLink 2 signing: the pure rules of quadbase.signing against pymavlink's own
signing, and the gate of the ground-station link (unsigned peers may read, not command;
bad signatures and replays are dropped, from any address)."""

from __future__ import annotations

import copy
import hashlib

import pytest
from helpers.flying_vehicle import hovering
from helpers.gcs_station import Clock, Gcs, feed, of_type
from pymavlink.dialects.v20 import common as mavlink

from firmware_py.commander import FlightMode
from firmware_py.gcs_link import GcsLink
from firmware_py.gcs_wire import OutgoingSigning
from firmware_py.loop import FlightController
from quadbase.signing import (
    EPOCH_2015_UNIX_S,
    KEY_ENV,
    SIGNATURE_BLOCK_LEN,
    Signing,
    SigningKeyError,
    Verdict,
    key_from_passphrase,
    load_key,
    parse_key,
    sign_frame,
    timestamp_from_unix,
)
from quadsitl.runner import vehicle_config_for
from simulator.airframe import PRESETS

M = mavlink
KEY = key_from_passphrase("correct horse battery staple")
OTHER_KEY = key_from_passphrase("not the key")
T0 = 1_750_000_000.0  # the tests' Unix time [s]
STAMP0 = timestamp_from_unix(T0)
ARM, FORCE = M.MAV_CMD_COMPONENT_ARM_DISARM, 21196
A, B = ("127.0.0.1", 45000), ("127.0.0.1", 45001)


def signer(key=KEY, stamp=STAMP0, sysid=255, compid=190, link_id=0):
    """A pymavlink packer that signs as a ground station with the key does."""
    mav = M.MAVLink(None, srcSystem=sysid, srcComponent=compid)
    mav.signing.secret_key, mav.signing.link_id = key, link_id
    mav.signing.sign_outgoing, mav.signing.timestamp = True, stamp
    return mav


def arm_frame(mav, force=True):
    return mav.command_long_encode(1, 1, ARM, 0, 1, FORCE if force else 0, 0, 0, 0, 0, 0).pack(mav)


# Keys -----------------------------------------------------------------------------------
def test_a_passphrase_key_is_its_sha256_as_mavproxy_makes_it():
    assert key_from_passphrase("abc").hex() == (
        "ba7816bf8f01cfea414140de5dae2223b00361a396177a9cb410ff61f20015ad")
    assert parse_key("abc\n") == hashlib.sha256(b"abc").digest()


def test_64_hex_digits_are_the_key_itself():
    assert parse_key("00ff" * 16) == bytes.fromhex("00ff" * 16)


@pytest.mark.parametrize("text", ["", "  \n"])
def test_an_empty_key_is_refused(text):
    with pytest.raises(SigningKeyError, match="empty"):
        parse_key(text)


def test_the_key_file_wins_over_the_environment_and_its_first_line_counts(tmp_path):
    path = tmp_path / "key.txt"
    path.write_text("pass phrase\nsecond line\n")
    assert load_key(path, {KEY_ENV: "other"}) == (key_from_passphrase("pass phrase"),
                                                   f"file {path}")
    assert load_key(None, {KEY_ENV: "other"}) == (key_from_passphrase("other"), f"${KEY_ENV}")
    assert load_key(None, {}) is None


def test_a_missing_or_empty_key_file_is_an_error_naming_it(tmp_path):
    with pytest.raises(SigningKeyError, match="nope.txt"):
        load_key(tmp_path / "nope.txt", {})
    (tmp_path / "empty.txt").write_text("\n")
    with pytest.raises(SigningKeyError, match="empty.txt: empty"):
        load_key(tmp_path / "empty.txt", {})


def test_time_stamps_count_10_us_from_2015():
    assert timestamp_from_unix(EPOCH_2015_UNIX_S) == 0
    assert timestamp_from_unix(EPOCH_2015_UNIX_S + 1.5) == 150_000
    assert timestamp_from_unix(0.0) == 0  # before 2015: clamped


# Signatures against pymavlink -----------------------------------------------------------
def test_a_frame_signed_by_pymavlink_verifies():
    assert Signing(KEY).check(arm_frame(signer()), T0) is Verdict.SIGNED


def test_a_frame_signed_here_verifies_with_pymavlink():
    packed = arm_frame(signer(key=OTHER_KEY))  # header flag and CRC of a signed frame
    ours = sign_frame(KEY, packed[:-SIGNATURE_BLOCK_LEN], 7, STAMP0 + 5)
    rx = M.MAVLink(None, srcSystem=1, srcComponent=1)
    rx.signing.secret_key = KEY
    (msg,) = rx.parse_buffer(ours)
    assert msg.get_signed() and msg.command == ARM
    assert rx.signing.goodsig_count == 1


def test_a_frame_signed_with_another_key_is_bad():
    assert Signing(KEY).check(arm_frame(signer(key=OTHER_KEY)), T0) is Verdict.BAD_SIGNATURE


@pytest.mark.parametrize("offset", [4, 5, 12, -16, -13, -10, -1],
                         ids=["seq", "sysid", "payload", "crc", "link-id", "stamp", "sig"])
def test_a_tampered_byte_breaks_the_signature(offset):
    frame = bytearray(arm_frame(signer()))
    frame[offset] ^= 0x01
    state = Signing(KEY)
    assert state.check(bytes(frame), T0) is Verdict.BAD_SIGNATURE
    assert state.streams == {}


def test_an_unsigned_frame_is_unsigned_and_a_truncated_signed_one_bad():
    state = Signing(KEY)
    plain = arm_frame(M.MAVLink(None, srcSystem=255, srcComponent=190))
    assert state.check(plain, T0) is Verdict.UNSIGNED
    assert state.check(arm_frame(signer())[:-1], T0) is Verdict.BAD_SIGNATURE


# Replay rule ---------------------------------------------------------------------------
def test_the_same_frame_twice_is_a_replay():
    state, frame = Signing(KEY), arm_frame(signer())
    assert state.check(frame, T0) is Verdict.SIGNED
    assert state.check(frame, T0) is Verdict.REPLAYED


def test_a_stream_needs_rising_time_stamps_and_streams_are_separate():
    state = Signing(KEY)
    assert state.check(arm_frame(signer(stamp=STAMP0 + 10)), T0) is Verdict.SIGNED
    assert state.check(arm_frame(signer(stamp=STAMP0 + 9)), T0) is Verdict.REPLAYED
    assert state.check(arm_frame(signer(stamp=STAMP0 + 9, link_id=1)), T0) is Verdict.SIGNED
    assert state.check(arm_frame(signer(stamp=STAMP0 + 9, compid=191)), T0) is Verdict.SIGNED
    assert state.check(arm_frame(signer(stamp=STAMP0 + 11)), T0) is Verdict.SIGNED


@pytest.mark.parametrize(("behind_s", "verdict"), [(59.0, Verdict.SIGNED),
                                                   (61.0, Verdict.TOO_OLD)])
def test_a_new_stream_may_lag_the_clock_one_minute(behind_s, verdict):
    frame = arm_frame(signer(stamp=timestamp_from_unix(T0 - behind_s)))
    assert Signing(KEY).check(frame, T0) is verdict


def test_a_new_stream_may_lag_the_newest_accepted_stamp_one_minute():
    state = Signing(KEY)
    ahead = timestamp_from_unix(T0 + 3600)  # a peer whose clock is an hour ahead
    assert state.check(arm_frame(signer(stamp=ahead, compid=1)), T0) is Verdict.SIGNED
    assert state.check(arm_frame(signer()), T0) is Verdict.TOO_OLD


def test_a_forged_frame_with_a_huge_time_stamp_does_not_lock_out_the_real_peer():
    state = Signing(KEY)
    forged = bytearray(arm_frame(signer(key=OTHER_KEY, stamp=2**48 - 2)))
    assert state.check(bytes(forged), T0) is Verdict.BAD_SIGNATURE
    assert state.timestamp < timestamp_from_unix(T0 + 1) and state.streams == {}
    assert state.check(arm_frame(signer()), T0) is Verdict.SIGNED


def test_outgoing_time_stamps_rise_even_when_the_clock_goes_back():
    state = Signing(KEY)
    first = state.outgoing_timestamp(T0)
    assert first == STAMP0
    assert state.outgoing_timestamp(T0) == first + 1
    assert state.outgoing_timestamp(T0 - 100) == first + 2
    state.check(arm_frame(signer(stamp=STAMP0 + 500)), T0)
    assert state.outgoing_timestamp(T0) == STAMP0 + 501


# The link's gate -----------------------------------------------------------------------
@pytest.fixture
def fc():
    return FlightController(vehicle_config_for(PRESETS["report"]))


def signed_link(fc, state=None, link_id=0, **kwargs):
    state = state if state is not None else Signing(KEY)
    return GcsLink(fc, clock=Clock(), destinations=(),
                   signing=OutgoingSigning(state, link_id, unix_clock=lambda: T0), **kwargs)


def send_raw(link, frame, address=A):
    """Replies to ``frame`` from ``address`` and the status texts that follow."""
    rx = M.MAVLink(None, srcSystem=255, srcComponent=190)
    out = link.handle_datagram(frame, address) + link.periodic(1000.0)
    return [m for data, _ in out for m in rx.parse_buffer(data) or []]


def texts(msgs):
    """The status texts, concatenated (long ones come in 50-character chunks)."""
    return "".join(m.text for m in of_type(msgs, "STATUSTEXT"))


def test_an_unsigned_arm_is_denied_and_the_vehicle_stays_disarmed(fc):
    feed(fc, 1)
    link = signed_link(fc)
    replies = send_raw(link, arm_frame(M.MAVLink(None, srcSystem=255, srcComponent=190)))
    assert [a.result for a in of_type(replies, "COMMAND_ACK")] == [M.MAV_RESULT_DENIED]
    assert "Unsigned COMPONENT_ARM_DISARM refused: signing required" in texts(replies)
    assert not fc.commander.armed and link.stats.unsigned_refused == 1


def test_a_signed_arm_is_accepted_and_the_answer_is_signed(fc):
    feed(fc, 1)
    link = signed_link(fc)
    rx = M.MAVLink(None, srcSystem=255, srcComponent=190)
    rx.signing.secret_key = KEY
    msgs = rx.parse_buffer(link.handle_datagram(arm_frame(signer()), A)[0][0])
    assert msgs[0].result == M.MAV_RESULT_ACCEPTED and msgs[0].get_signed()
    assert fc.commander.armed and link.stats.signed == 1


def test_telemetry_is_signed_yet_readable_without_the_key(fc):
    link = signed_link(fc)
    data = [d for d, _ in link.handle_datagram(
        signer().heartbeat_encode(M.MAV_TYPE_GCS, 8, 0, 0, 4).pack(signer()), A)
        + link.periodic(1000.0)]
    assert data and all(d[2] & 0x01 for d in data)  # MAVLINK_IFLAG_SIGNED
    plain = M.MAVLink(None, srcSystem=255, srcComponent=190)
    assert "HEARTBEAT" in [m.get_type() for d in data for m in plain.parse_buffer(d) or []]
    checker = Signing(KEY)
    assert all(checker.check(d, T0) is Verdict.SIGNED for d in data)


def test_a_replay_from_another_address_is_dropped(fc):
    feed(fc, 1)
    link, mav = signed_link(fc), signer()
    arm = arm_frame(mav)
    send_raw(link, arm, A)
    disarm = mav.command_long_encode(1, 1, ARM, 0, 0, FORCE, 0, 0, 0, 0, 0).pack(mav)
    send_raw(link, disarm, A)
    assert not fc.commander.armed
    replies = send_raw(link, arm, B)
    assert of_type(replies, "COMMAND_ACK") == [] and not fc.commander.armed
    assert "Replayed signed message dropped" in texts(replies)
    assert link.stats.replayed == 1


def test_a_frame_taken_on_one_socket_is_a_replay_on_the_other(fc):
    feed(fc, 1)
    state = Signing(KEY)
    gcs_link, api_link = signed_link(fc, state, 0), signed_link(fc, state, 1)
    arm = arm_frame(signer())
    send_raw(gcs_link, arm)
    fc.disarm(force=True)
    assert of_type(send_raw(api_link, arm), "COMMAND_ACK") == [] and not fc.commander.armed


def test_a_forged_frame_is_dropped_and_the_real_peer_still_commands(fc):
    feed(fc, 1)
    link = signed_link(fc)
    replies = send_raw(link, arm_frame(signer(key=OTHER_KEY, stamp=2**48 - 2)), B)
    assert of_type(replies, "COMMAND_ACK") == [] and not fc.commander.armed
    assert "Badly signed message dropped" in texts(replies) and link.stats.bad_signature == 1
    acks = of_type(send_raw(link, arm_frame(signer())), "COMMAND_ACK")
    assert [a.result for a in acks] == [M.MAV_RESULT_ACCEPTED] and fc.commander.armed


def test_unsigned_param_set_is_refused_and_the_old_value_echoed(fc):
    link = signed_link(fc)
    before = link.params.get("ALT_P")
    mav = M.MAVLink(None, srcSystem=255, srcComponent=190)
    replies = send_raw(link, mav.param_set_encode(1, 1, b"ALT_P", before + 1, 9).pack(mav))
    assert [p.param_value for p in of_type(replies, "PARAM_VALUE")] == [before]
    assert "Param set: ALT_P: unsigned PARAM_SET refused: signing required" in texts(replies)
    assert link.params.get("ALT_P") == before


def test_unsigned_sticks_are_refused_and_are_no_rc_input(fc):
    link = signed_link(fc)
    mav = M.MAVLink(None, srcSystem=255, srcComponent=190)
    replies = send_raw(link, mav.manual_control_encode(1, 0, 0, 800, 0, 0).pack(mav))
    assert "Unsigned MANUAL_CONTROL refused" in texts(replies)
    assert fc.sticks is None and not link.rc_lost(1e9)


def _long(command, *p):
    return lambda mav: mav.command_long_encode(1, 1, command, 0, *(list(p) + [0] * (7 - len(p))))


STATE_CHANGES = [  # build(mav) -> message; none of them may change the hovering vehicle
    _long(ARM, 0, FORCE),
    _long(M.MAV_CMD_NAV_LAND),
    _long(M.MAV_CMD_DO_SET_MODE, M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 0),
    _long(M.MAV_CMD_PREFLIGHT_STORAGE, 1),
    lambda mav: mav.set_mode_encode(1, M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 9),
    lambda mav: mav.param_set_encode(1, 1, b"ALT_P", 9.0, 9),
    lambda mav: mav.manual_control_encode(1, 500, 500, 900, 0, 0),
    lambda mav: mav.rc_channels_override_encode(1, 1, 1900, 1500, 1900, 1500,
                                                *[0] * 14),
    lambda mav: mav.set_position_target_local_ned_encode(
        0, 1, 1, M.MAV_FRAME_LOCAL_NED, 0b110111111011, 0, 0, -6, 0, 0, 0, 0, 0, 0, 0, 0),
    lambda mav: mav.set_attitude_target_encode(0, 1, 1, 0, [0.96, 0.26, 0, 0], 0, 0, 0, 0.5),
    lambda mav: mav.mission_count_encode(1, 1, 2),
    lambda mav: mav.mission_clear_all_encode(1, 1),
    lambda mav: mav.setup_signing_encode(1, 1, list(OTHER_KEY), 1),
]


@pytest.mark.parametrize("build", STATE_CHANGES,
                         ids=["disarm", "land", "mode", "storage", "set_mode", "param_set",
                              "manual", "rc", "position", "attitude", "mission", "clear",
                              "setup_signing"])
def test_no_unsigned_state_change_reaches_the_vehicle(build):
    f = hovering()
    f.fc.set_mode(FlightMode.GUIDED)
    twin = copy.deepcopy(f)
    state = Signing(KEY)
    link = signed_link(f.fc, state)
    mav = M.MAVLink(None, srcSystem=255, srcComponent=190)
    replies = send_raw(link, build(mav).pack(mav))
    assert "refused: signing required" in texts(replies)
    assert state.key == KEY and link.stats.unsigned_refused == 1
    f.run(0.5)
    twin.run(0.5)
    assert f.outputs == twin.outputs and f.fc.commander.mode is twin.fc.commander.mode
    assert f.fc.sticks == twin.fc.sticks and f.fc.guided == twin.fc.guided


@pytest.mark.parametrize("read_only", [True, False])
def test_unsigned_read_only_requests_are_served_as_configured(fc, read_only):
    link = signed_link(fc, Signing(KEY, unsigned_read_only=read_only))
    mav = M.MAVLink(None, srcSystem=255, srcComponent=190)
    requests = [mav.param_request_read_encode(1, 1, b"ALT_P", -1),
                mav.command_long_encode(1, 1, M.MAV_CMD_REQUEST_MESSAGE, 0,
                                        M.MAVLINK_MSG_ID_AUTOPILOT_VERSION, 0, 0, 0, 0, 0, 0),
                mav.mission_request_list_encode(1, 1, 0)]
    replies = [m for r in requests for m in send_raw(link, r.pack(mav))]
    served = {m.get_type() for m in replies} & {"PARAM_VALUE", "AUTOPILOT_VERSION",
                                                "MISSION_COUNT"}
    if read_only:
        assert served == {"PARAM_VALUE", "AUTOPILOT_VERSION", "MISSION_COUNT"}
        assert link.stats.unsigned_refused == 0
    else:
        assert served == set() and link.stats.unsigned_refused == 3
        assert "Unsigned PARAM_REQUEST_READ refused" in texts(replies)


def test_without_read_only_service_an_unsigned_heartbeat_is_ignored_silently(fc):
    link = signed_link(fc, Signing(KEY, unsigned_read_only=False))
    plain = M.MAVLink(None, srcSystem=255, srcComponent=190)
    replies = send_raw(link, plain.heartbeat_encode(M.MAV_TYPE_GCS, 8, 0, 0, 4).pack(plain))
    assert replies == [] and A not in link.peers and link.stats.unsigned_refused == 0


def test_only_a_signed_heartbeat_counts_for_the_link_loss_failsafe(fc):
    link = signed_link(fc)
    plain = M.MAVLink(None, srcSystem=255, srcComponent=190)
    send_raw(link, plain.heartbeat_encode(M.MAV_TYPE_GCS, 8, 0, 0, 4).pack(plain), A)
    assert A in link.peers  # it gets telemetry
    assert not link.gcs_lost(1e9)  # but never counted as a ground station
    mav = signer()
    send_raw(link, mav.heartbeat_encode(M.MAV_TYPE_GCS, 8, 0, 0, 4).pack(mav), B)
    assert link.gcs_lost(1e9)


def test_a_signed_setup_signing_changes_the_key():
    fc = FlightController(vehicle_config_for(PRESETS["report"]))
    feed(fc, 1)
    link = signed_link(fc)
    mav = signer()
    new = key_from_passphrase("new one")
    replies = send_raw(link, mav.setup_signing_encode(1, 1, list(new), STAMP0).pack(mav))
    assert "Signing key changed by SETUP_SIGNING" in texts(replies)
    assert of_type(send_raw(link, arm_frame(mav)), "COMMAND_ACK") == []  # the old key
    acks = of_type(send_raw(link, arm_frame(signer(key=new, stamp=STAMP0 + 99))),
                   "COMMAND_ACK")
    assert [a.result for a in acks] == [M.MAV_RESULT_ACCEPTED]


def test_setup_signing_cannot_turn_signing_on(fc):
    link = GcsLink(fc, clock=Clock(), destinations=())
    gcs = Gcs(link)
    replies = gcs.send(gcs.mav.setup_signing_encode(1, 1, list(KEY), STAMP0))
    assert "SETUP_SIGNING refused: signing is off" in texts(replies)
    assert not link.signing.state.enabled


# The processes' options ---------------------------------------------------------------
def test_quad_fc_refuses_to_start_with_an_unreadable_key_file(tmp_path, capsys):
    from firmware_py.__main__ import main

    missing = tmp_path / "missing.key"
    assert main(["--signing-key-file", str(missing), "--hil-bind", "127.0.0.1:0"]) == 2
    assert f"signing key file {missing}" in capsys.readouterr().err


def test_quadsitl_up_checks_the_key_before_starting_anything(tmp_path, capsys):
    from quadsitl.cli import main

    (tmp_path / "empty.key").write_text("")
    assert main(["up", "--signing-key-file", str(tmp_path / "empty.key")]) == 2
    assert "empty first line" in capsys.readouterr().err


def test_the_stack_banner_says_signing_is_on_and_never_shows_the_key(tmp_path):
    from quadsitl.stack import StackConfig, connection_help

    key = tmp_path / "k.key"
    cfg = StackConfig(signing_key_file=key)
    text = connection_help(cfg, f"file {key}")
    assert "MAVLink signing is on (key from file" in text
    assert "signing key PASSPHRASE" in text and f"--signing-key-file {key}" in text
    assert "signing" not in connection_help(StackConfig())
