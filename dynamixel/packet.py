"""Protocol 2.0 packets: CRC-16, byte stuffing, encoding and stream decoding.

Layout: FF FF FD 00 | ID | LEN_L LEN_H | INST | params | CRC_L CRC_H, where LEN
counts INST + (stuffed) params + CRC. Stuffing turns every FF FF FD inside
INST..params into FF FF FD FD; the CRC covers the stuffed bytes.
"""

from __future__ import annotations

import struct
from typing import NamedTuple

from dynamixel.protocol import BROADCAST_ID, CRC_POLY, CRC_SIZE, HEADER, STUFF_BYTE, Instruction


def _crc_table() -> tuple[int, ...]:
    table = []
    for i in range(256):
        crc = i << 8
        for _ in range(8):
            crc = ((crc << 1) ^ CRC_POLY) if crc & 0x8000 else (crc << 1)
        table.append(crc & 0xFFFF)
    return tuple(table)


_TABLE = _crc_table()
_WORDS: tuple[int, ...] | None = None  # the CRC of every 2-byte word from 0, built on first use
_SHORT = 6  # [bytes] below this, byte by byte is quicker than building the word view


def prepare_crc() -> None:
    """Build the CRC's word table now (~20 ms, once per process) rather than in the first
    packet's CRC, where it would make that reply late: the virtual chain and the driver's
    port thread call it before they serve or talk."""
    _word_table()


def _word_table() -> tuple[int, ...]:
    """_WORDS[w]: the register after feeding the big-endian word w (2 bytes) from 0. Feeding
    2 bytes shifts the old 16-bit register right out, so from any register r the next one
    is _WORDS[r ^ w]: one lookup per 2 bytes instead of the shifts and masks of 2 bytes."""
    global _WORDS
    if _WORDS is None:
        t = _TABLE
        _WORDS = tuple(((c << 8) & 0xFFFF) ^ t[(c >> 8) ^ lo] for c in t for lo in range(256))
    return _WORDS


def crc16(data: bytes | bytearray, crc: int = 0) -> int:
    """CRC-16/BUYPASS (poly 0x8005, init 0, MSB first): the Dynamixel packet CRC."""
    n = len(data)
    if n >= _SHORT:
        try:
            raw = data if type(data) is bytes else bytes(data)
        except (TypeError, ValueError):  # not bytes (ints above 255): byte by byte below
            raw = None
        if raw is not None:
            crc &= 0xFFFF  # only the low 16 bits of a starting value reach the result
            t = _WORDS or _word_table()
            for w in struct.unpack_from(f">{n >> 1}H", raw):
                crc = t[crc ^ w]
            if n & 1:
                crc = ((crc << 8) & 0xFFFF) ^ _TABLE[(crc >> 8) ^ raw[-1]]
            return crc
    for b in data:
        crc = ((crc << 8) ^ _TABLE[((crc >> 8) ^ b) & 0xFF]) & 0xFFFF
    return crc


def crc16_bitwise(data: bytes | bytearray, crc: int = 0) -> int:
    """The same CRC by its definition, one bit at a time (the reference the tables are
    checked against; slow)."""
    for b in data:
        crc ^= (b & 0xFF) << 8
        for _ in range(8):
            crc = ((crc << 1) ^ CRC_POLY) if crc & 0x8000 else (crc << 1)
            crc &= 0xFFFF
    return crc


_STUFF_AT = HEADER[:3]  # FF FF FD: stuffing puts FD after it
_STUFFED = HEADER[:3] + bytes((STUFF_BYTE,))  # FF FF FD FD: unstuffing drops that FD


def stuff(body: bytes | bytearray) -> bytes:
    """Insert FD after every FF FF FD in `body` (INST through the last parameter)."""
    if _STUFF_AT not in body:  # nothing to stuff (nearly every packet): skip the byte loop
        return bytes(body)
    out = bytearray()
    run = 0  # how much of FF FF FD the tail of `out` matches
    for b in body:
        out.append(b)
        if run == 2 and b == 0xFD:
            out.append(STUFF_BYTE)
            run = 0
        elif b == 0xFF:
            run = 2 if run >= 1 else 1
        else:
            run = 0
    return bytes(out)


def unstuff(body: bytes | bytearray) -> bytes:
    """Drop the FD that follows every FF FF FD (inverse of `stuff`)."""
    if _STUFFED not in body:  # no FF FF FD FD: nothing to drop
        return bytes(body)
    out = bytearray()
    i, n = 0, len(body)
    while i < n:
        out.append(body[i])
        if body[i] == 0xFD and i >= 2 and body[i - 1] == 0xFF and body[i - 2] == 0xFF:
            # body[i-2:i+1] is the pattern; a following FD is the stuffing byte
            if i + 1 < n and body[i + 1] == STUFF_BYTE:
                i += 1
        i += 1
    return bytes(out)


def encode(dxl_id: int, instruction: int, params: bytes | bytearray = b"") -> bytes:
    """A complete packet: header, id, length, stuffed INST+params, CRC."""
    body = stuff(bytes((instruction,)) + bytes(params))
    length = len(body) + CRC_SIZE
    head = HEADER + bytes((dxl_id & 0xFF, length & 0xFF, length >> 8))
    crc = crc16(head + body)
    return head + body + bytes((crc & 0xFF, crc >> 8))


def encode_status(dxl_id: int, error: int, params: bytes | bytearray = b"") -> bytes:
    """A status packet (INST 0x55): error byte, then the parameters."""
    return encode(dxl_id, Instruction.STATUS, bytes((error,)) + bytes(params))


class Packet(NamedTuple):
    """One decoded packet; `params` is unstuffed (status packets: error byte first)."""

    id: int
    instruction: int
    params: bytes
    crc_ok: bool
    raw: bytes

    @property
    def is_broadcast(self) -> bool:
        return self.id == BROADCAST_ID


def decode(raw: bytes) -> Packet:
    """Decode exactly one complete packet (as `PacketDecoder` yields them)."""
    length = raw[5] | (raw[6] << 8)
    body = raw[7 : 7 + length - 2]
    crc = raw[5 + 2 + length - 2] | (raw[5 + 2 + length - 1] << 8)
    ok = crc16(raw[: 7 + length - 2]) == crc
    data = unstuff(body)
    return Packet(raw[4], data[0], bytes(data[1:]), ok, bytes(raw))


class PacketDecoder:
    """Incremental decoder: feed bytes as they arrive, take complete packets.

    Garbage before a header is skipped; a length that cannot be right (under 3
    or over `max_length`) drops the header's first byte and resynchronises.
    """

    def __init__(self, max_length: int = 1024) -> None:
        self._buf = bytearray()
        self.max_length = max_length
        self.skipped = 0  # bytes discarded while hunting for a header

    def feed(self, data: bytes) -> list[Packet]:
        self._buf += data
        out: list[Packet] = []
        while True:
            start = self._buf.find(HEADER[:3])
            if start < 0:
                keep = 2 if self._buf.endswith(b"\xff\xff") else 1 if self._buf.endswith(b"\xff") else 0
                self.skipped += len(self._buf) - keep
                del self._buf[: len(self._buf) - keep]
                return out
            if start:
                self.skipped += start
                del self._buf[:start]
            if len(self._buf) < 7:
                return out
            length = self._buf[5] | (self._buf[6] << 8)
            if self._buf[3] != 0x00 or length < 3 or length > self.max_length:
                self.skipped += 1
                del self._buf[:1]
                continue
            total = 7 + length
            if len(self._buf) < total:
                return out
            raw = bytes(self._buf[:total])
            del self._buf[:total]
            out.append(decode(raw))

    @property
    def pending(self) -> int:
        return len(self._buf)


# -- Fast Sync Read (0x8A): one status packet from BROADCAST_ID for all the servos read --
# FF FF FD 00 | FE | LEN | 55 | ERR1 ID1 DATA1 CRC1 | ERR2 ID2 DATA2 CRC2 | ... where each
# servo appends its block to the packet the previous one started, CRC_k being the CRC of
# the packet so far (so the last one is the packet's own CRC). The servos do not stuff it.
FAST_BLOCK_EXTRA = 4  # bytes per servo around its data: error, id, CRC (2)


def fast_status_length(n_servos: int, length: int) -> int:
    """LEN of the status packet answering a Fast Sync Read of `length` bytes from n servos."""
    return 1 + n_servos * (length + FAST_BLOCK_EXTRA)


def fast_status_head(n_servos: int, length: int) -> bytes:
    """The bytes before the first servo's block (header, id FE, LEN, INST 0x55)."""
    n = fast_status_length(n_servos, length)
    return HEADER + bytes((BROADCAST_ID, n & 0xFF, n >> 8, Instruction.STATUS))


def fast_status_block(error: int, dxl_id: int, data: bytes, crc: int) -> tuple[bytes, int]:
    """One servo's block given the CRC of the packet before it -> (block, the CRC of the
    packet with the block, its own CRC bytes included)."""
    body = bytes((error, dxl_id)) + bytes(data)
    crc = crc16(body, crc)
    tail = bytes((crc & 0xFF, crc >> 8))
    return body + tail, crc16(tail, crc)


def split_fast_status(raw: bytes | bytearray | list[int], ids: list[int] | tuple[int, ...],
                      length: int) -> dict[int, tuple[int, bytes]] | None:
    """{id: (error byte, data)} from a whole Fast Sync Read status packet (its CRC already
    checked), or None when it is not the answer of `ids` in that order with `length` bytes
    each (another packet, or a chain that stopped part way)."""
    raw = bytes(raw)
    if (len(raw) < len(HEADER) + 4 or raw[4] != BROADCAST_ID or raw[7] != Instruction.STATUS
            or raw[5] | (raw[6] << 8) != fast_status_length(len(ids), length)):
        return None
    out, k = {}, len(HEADER) + 4
    for dxl_id in ids:
        block = raw[k : k + length + FAST_BLOCK_EXTRA]
        if len(block) < length + FAST_BLOCK_EXTRA or block[1] != dxl_id:
            return None
        out[dxl_id] = (block[0], block[2 : 2 + length])
        k += length + FAST_BLOCK_EXTRA
    return out
