"""Protocol 2.0 codec: CRC against the e-manual vectors, stuffing, stream decoding."""

from hypothesis import given
from hypothesis import strategies as st

from dynamixel.packet import PacketDecoder, crc16, decode, encode, encode_status, stuff, unstuff
from dynamixel.protocol import Instruction


def test_crc_check_value():
    assert crc16(b"123456789") == 0xFEE8  # CRC-16/BUYPASS check value


def test_ping_instruction_matches_emanual():
    assert encode(1, Instruction.PING) == bytes.fromhex("FF FF FD 00 01 03 00 01 19 4E")


def test_ping_status_matches_emanual():
    # e-manual: ping status of ID 1, model 1030 (0x0406), firmware 0x26 ends "... 55 00 06 04 26 65 5D"
    pkt = encode_status(1, 0, bytes((0x06, 0x04, 0x26)))
    assert pkt.endswith(bytes.fromhex("55 00 06 04 26 65 5D"))
    assert pkt[:7] == bytes.fromhex("FF FF FD 00 01 07 00")


def test_stuffing_inserts_fd_and_length_counts_it():
    params = bytes.fromhex("FF FF FD 01")
    pkt = encode(1, Instruction.WRITE, params)
    assert bytes.fromhex("FF FF FD FD 01") in pkt
    assert pkt[5] | pkt[6] << 8 == 1 + 5 + 2  # inst + stuffed params + crc
    assert decode(pkt).params == params and decode(pkt).crc_ok


@given(st.binary(max_size=300))
def test_stuff_round_trip(body):
    stuffed = stuff(body)
    assert unstuff(stuffed) == body
    # no unstuffed FF FF FD remains in a stuffed body: each is followed by FD
    i = stuffed.find(b"\xff\xff\xfd")
    while i >= 0:
        assert stuffed[i + 3 : i + 4] == b"\xfd"
        i = stuffed.find(b"\xff\xff\xfd", i + 4)


@given(st.integers(0, 252), st.sampled_from(list(Instruction)), st.binary(max_size=200))
def test_encode_decode_round_trip(dxl_id, inst, params):
    p = decode(encode(dxl_id, inst, params))
    assert (p.id, p.instruction, p.params, p.crc_ok) == (dxl_id, inst, params, True)


@given(st.lists(st.binary(max_size=40), min_size=1, max_size=5), st.binary(max_size=20), st.integers(1, 7))
def test_decoder_survives_garbage_and_split_reads(bodies, garbage, chunk):
    stream = garbage.replace(b"\xff", b"\x00") + b"".join(encode(7, Instruction.WRITE, b) for b in bodies)
    dec, got = PacketDecoder(), []
    for k in range(0, len(stream), chunk):
        got += dec.feed(stream[k : k + chunk])
    assert [p.params for p in got] == bodies
    assert all(p.crc_ok for p in got)


def test_corrupt_crc_is_flagged():
    pkt = bytearray(encode(3, Instruction.READ, bytes((10, 0, 4, 0))))
    pkt[-1] ^= 0xFF
    (p,) = PacketDecoder().feed(bytes(pkt))
    assert not p.crc_ok and p.id == 3
