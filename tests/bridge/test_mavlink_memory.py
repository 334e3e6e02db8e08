"""The in-memory MAVLink pair: real packets both ways, in order, no sockets, no threads."""

import threading

import pytest
from pymavlink import mavutil

from bridge.mavlink.ardusub import ArduSubLink
from bridge.mavlink.memory import memory_pair

mav = mavutil.mavlink


def test_round_trip_both_ways_keeps_order_and_ids():
    a, b = memory_pair()
    for i in range(50):
        a.mav.named_value_int_send(i * 10, b"n", i)
    b.mav.command_long_send(1, 1, mav.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0, 0, 0)
    got = [b.recv_msg() for _ in range(50)]
    assert [m.value for m in got] == list(range(50))
    assert {(m.get_srcSystem(), m.get_srcComponent()) for m in got} == {(1, 1)}
    assert [m.get_seq() for m in got] == list(range(50))
    cmd = a.recv_msg()
    assert cmd.get_type() == "COMMAND_LONG" and cmd.param1 == 1.0
    assert (cmd.get_srcSystem(), cmd.get_srcComponent()) == (255, 190)
    assert a.recv_msg() is None and b.recv_msg() is None  # empty: None at once
    assert a.pending() == 0 == b.pending()


def test_partial_reads_reassemble_packets():
    a, b = memory_pair()
    a.mav.heartbeat_send(12, 3, 81, 19, 3)
    raw = b.recv()
    assert len(raw) == 21  # MAVLink 2 heartbeat: 10 header + 9 payload + 2 CRC bytes
    b.inbox.extend(raw[:5])
    assert b.recv_msg() is None  # half a packet: nothing yet
    b.inbox.extend(raw[5:])
    hb = b.recv_msg()
    assert hb.get_type() == "HEARTBEAT" and hb.custom_mode == 19


def test_corrupted_bytes_are_bad_data_and_the_stream_resynchronises():
    a, b = memory_pair()
    a.mav.heartbeat_send(12, 3, 81, 19, 3)
    raw = bytearray(b.recv())
    raw[-1] ^= 0xFF  # break the CRC
    b.inbox.extend(raw)
    a.mav.heartbeat_send(12, 3, 81, 4, 3)
    kinds = [m.get_type() for m in iter(b.recv_msg, None)]
    assert kinds[0] == "BAD_DATA" and kinds[-1] == "HEARTBEAT"


def test_signing_is_checked_across_the_pair():
    key = bytes(range(32))
    a, b = memory_pair()
    a.setup_signing(key, sign_outgoing=True, initial_timestamp=1000, link_id=1)
    b.setup_signing(key, sign_outgoing=True, initial_timestamp=1000, link_id=2)
    a.mav.heartbeat_send(12, 3, 81, 19, 3)
    assert b.recv_msg().get_type() == "HEARTBEAT"
    c, d = memory_pair()
    d.setup_signing(key, sign_outgoing=True, initial_timestamp=1000, link_id=3)
    c.mav.heartbeat_send(12, 3, 81, 19, 3)  # unsigned
    assert d.recv_msg().get_type() == "BAD_DATA"


def test_closed_end_delivers_nothing():
    a, b = memory_pair()
    b.close()
    a.mav.heartbeat_send(12, 3, 81, 19, 3)
    assert b.pending() == 0 and b.recv_msg() is None
    assert a.bytes_written == 0


def test_memory_pair_rejects_bad_ids():
    with pytest.raises(ValueError, match=r"memory_pair a_system: expected 1\.\.255, found 0"):
        memory_pair(a_system=0)


def test_threaded_link_over_a_memory_connection_records_its_tlog(tmp_path):
    a, b = memory_pair()
    a.mav.heartbeat_send(12, 3, 81, 19, 3)  # the vehicle's heartbeat is waiting
    tlog = tmp_path / "mem.tlog"
    before = threading.active_count()
    link = ArduSubLink("mem:sim", tlog_path=tlog, connection=b)
    link.connect(2.0)
    assert threading.active_count() == before + 2  # threaded: receiver and sender
    link.close()
    assert threading.active_count() == before
    assert link.telemetry.mode == "MANUAL" and b.closed
    log = mavutil.mavlink_connection(str(tlog))
    recorded = [(m.get_type(), m.get_srcSystem()) for m in iter(log.recv_msg, None)]
    assert recorded[0] == ("HEARTBEAT", 1)
    # what the link sent after connecting: its GCS heartbeat and the telemetry requests
    assert ("HEARTBEAT", 255) in recorded and ("COMMAND_LONG", 255) in recorded


def test_link_refuses_a_connection_with_another_system_id():
    _, b = memory_pair(b_system=42)
    with pytest.raises(ValueError, match=r"expected source system 255 \(gcs_sysid\), found 42"):
        ArduSubLink("mem:sim", connection=b)


def test_link_refuses_driver_or_connection_on_a_replay(tmp_path):
    _, b = memory_pair()
    with pytest.raises(ValueError, match=r"replay .* expected no driver and no connection"):
        ArduSubLink(str(tmp_path / "x.tlog"), connection=b)
