"""MCAP records (https://mcap.dev/spec) as the writer lays them out and the checker reads them back.

The file's magic, the record opcodes, the footer's size and the framing of a record and of a string:
what :mod:`terrain_mapping.bag.writer` and :mod:`terrain_mapping.bag.checks` share (read as
``records.OP_CHUNK``). Package-internal: not in the face of :mod:`terrain_mapping.bag`.
"""

from __future__ import annotations

import struct

__all__: list[str] = []

MAGIC = b"\x89MCAP0\r\n"
OP_HEADER, OP_FOOTER, OP_SCHEMA, OP_CHANNEL, OP_MESSAGE = 0x01, 0x02, 0x03, 0x04, 0x05
OP_CHUNK, OP_MESSAGE_INDEX, OP_CHUNK_INDEX, OP_STATISTICS = 0x06, 0x07, 0x08, 0x0B
OP_METADATA, OP_METADATA_INDEX, OP_SUMMARY_OFFSET, OP_DATA_END = 0x0C, 0x0D, 0x0E, 0x0F
#: Footer record: opcode, length 20, summary_start, summary_offset_start, summary_crc; then the magic.
FOOTER_BYTES = 1 + 8 + 20


def record(op: int, body: bytes) -> bytes:
    """A record: opcode, little-endian u64 length, body."""
    return struct.pack("<BQ", op, len(body)) + body


def string(text: str) -> bytes:
    """An MCAP string: u32 length, UTF-8 bytes."""
    raw = text.encode()
    return struct.pack("<I", len(raw)) + raw
