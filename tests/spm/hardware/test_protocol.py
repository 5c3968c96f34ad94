"""Protocol 2.0 packets: known packets, CRC, stuffing, the stream parser."""

from __future__ import annotations

import math

import pytest
from dynamixel_sdk import Protocol2PacketHandler
from hypothesis import given, settings
from hypothesis import strategies as st

from spm_mechanism.hardware import protocol as P

SDK = Protocol2PacketHandler()

# Examples printed in the ROBOTIS e-Manual (Protocol 2.0) and the issue.
KNOWN = [
    ("FF FF FD 00 01 03 00 01 19 4E", lambda: P.encode_instruction(1, P.INST_PING)),
    ("FF FF FD 00 01 07 00 55 00 06 04 26 65 5D", lambda: P.encode_status(1, 0, bytes([0x06, 0x04, 0x26]))),
    ("FF FF FD 00 01 07 00 02 84 00 04 00 1D 15", lambda: P.encode_instruction(1, P.INST_READ, P.u16(132) + P.u16(4))),
    ("FF FF FD 00 01 09 00 03 74 00 00 02 00 00 CA 89", lambda: P.encode_instruction(1, P.INST_WRITE, P.u16(116) + P.u32(512))),
]


@pytest.mark.parametrize("hexstr,make", KNOWN, ids=["ping", "ping-status", "read", "write"])
def test_known_packets_encode_and_decode(hexstr: str, make) -> None:
    raw = bytes.fromhex(hexstr)
    assert make() == raw
    pkt = P.decode_packet(raw)
    assert pkt.id == raw[4]
    if pkt.is_status:
        assert P.encode_status(pkt.id, pkt.error, pkt.params) == raw
    else:
        assert P.encode_instruction(pkt.id, pkt.instruction, pkt.params) == raw


def test_crc_check_value() -> None:
    # CRC-16/BUYPASS (poly 0x8005, init 0, no reflection): check value of "123456789".
    assert P.crc16(b"123456789") == 0xFEE8


@given(st.binary(max_size=200))
def test_crc_matches_the_sdk_table(data: bytes) -> None:
    assert P.crc16(data) == SDK.updateCRC(0, list(data), len(data))


@given(st.binary(max_size=60), st.binary(max_size=60))
def test_crc_is_incremental(a: bytes, b: bytes) -> None:
    assert P.crc16(b, P.crc16(a)) == P.crc16(a + b)


# Bodies rich in the header pattern.
bodies = st.lists(st.sampled_from([0xFF, 0xFD, 0x00, 0x55, 0x01]), max_size=40).map(bytes)


@given(bodies)
def test_stuffing_round_trips(body: bytes) -> None:
    s = P.stuff(body)
    assert P.unstuff(s) == body
    # one FD per FF FF FD (the pattern cannot overlap itself)
    assert len(s) == len(body) + body.count(b"\xff\xff\xfd")
    # after stuffing, every FF FF FD is followed by the stuffed FD
    i = s.find(b"\xff\xff\xfd")
    while i >= 0:
        assert s[i + 3 : i + 4] == b"\xfd"
        i = s.find(b"\xff\xff\xfd", i + 4)


@given(st.integers(0, 0xFD), st.sampled_from([P.INST_WRITE, P.INST_READ, P.INST_SYNC_WRITE]), bodies)
def test_stuffing_agrees_with_the_sdk(dxl_id: int, inst: int, params: bytes) -> None:
    packet = P.encode_instruction(dxl_id, inst, params)
    length = len(params) + 3
    tx = [0xFF, 0xFF, 0xFD, 0x00, dxl_id, length & 0xFF, length >> 8, inst, *params, 0, 0]
    tx = SDK.addStuffing(tx)
    total = (tx[5] | tx[6] << 8) + 7
    crc = SDK.updateCRC(0, tx, total - 2)
    tx[total - 2 : total] = [crc & 0xFF, crc >> 8]
    assert bytes(tx[:total]) == packet
    assert P.decode_packet(packet).params == params
    # The SDK un-stuffs in place and then looks back at bytes it has already
    # shifted, so it misreads e.g. FF FF FD FF FD FD; compare where that cannot bite.
    if b"\xfd\xfd" not in params:
        back = SDK.removeStuffing(list(packet))
        assert bytes(back[8 : 8 + len(params)]) == params


def test_unstuffing_where_the_sdk_slips() -> None:
    params = bytes.fromhex("FF FF FD FF FD FD")
    packet = P.encode_instruction(0, P.INST_WRITE, params)
    assert packet[8:15] == bytes.fromhex("FF FF FD FD FF FD FD")  # one stuffed FD, per the rule
    assert P.decode_packet(packet).params == params


@given(st.integers(0, 0xFD), st.integers(0, 0xFF), bodies)
def test_status_round_trip(dxl_id: int, error: int, params: bytes) -> None:
    pkt = P.decode_packet(P.encode_status(dxl_id, error, params))
    assert (pkt.id, pkt.error, pkt.params, pkt.is_status) == (dxl_id, error, params, True)


@settings(max_examples=60)
@given(st.integers(0, 0xFD), bodies, st.data())
def test_any_corrupted_byte_is_detected(dxl_id: int, params: bytes, data: st.DataObject) -> None:
    raw = bytearray(P.encode_instruction(dxl_id, P.INST_WRITE, params))
    i = data.draw(st.integers(4, len(raw) - 1), label="byte")
    raw[i] ^= data.draw(st.integers(1, 255), label="xor")
    with pytest.raises(P.PacketError):
        P.decode_packet(bytes(raw))


@settings(max_examples=50)
@given(st.lists(st.tuples(st.integers(0, 0xFD), bodies), min_size=1, max_size=6), st.data())
def test_stream_parser_reassembles_split_and_noisy_streams(packets, data: st.DataObject) -> None:
    stream = b""
    for dxl_id, params in packets:
        stream += data.draw(st.binary(max_size=4).filter(lambda g: b"\xff" not in g), label="garbage")
        stream += P.encode_instruction(dxl_id, P.INST_WRITE, params)
    cuts = sorted(data.draw(st.lists(st.integers(0, len(stream)), max_size=8), label="cuts"))
    parser = P.StreamParser()
    got = []
    prev = 0
    for c in [*cuts, len(stream)]:
        got += list(parser.feed(stream[prev:c]))
        prev = c
    assert [(p.id, p.params) for p in got] == packets


def test_stream_parser_reports_crc_errors_and_resynchronises() -> None:
    good = P.encode_instruction(2, P.INST_PING)
    bad = bytearray(P.encode_instruction(1, P.INST_PING))
    bad[-1] ^= 0xFF
    out = list(P.StreamParser().feed(bytes(bad) + good))
    assert isinstance(out[0], P.CrcError) and out[0].id == 1
    assert isinstance(out[1], P.Packet) and out[1].id == 2


@given(st.integers(0, 4095))
def test_tick_conversion_round_trips(ticks: int) -> None:
    assert P.rad_to_ticks(P.ticks_to_rad(ticks)) == ticks
    assert abs(P.ticks_to_rad(ticks)) <= math.pi


def test_units() -> None:
    assert math.isclose(math.degrees(P.RAD_PER_TICK), 0.088, rel_tol=0.01)
    assert math.isclose(P.RAD_S_PER_VELOCITY_UNIT * 60 / (2 * math.pi), 0.229)
    assert P.signed32(0x80000000) == -(2**31) and P.signed32(5) == 5
