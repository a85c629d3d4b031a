"""MCAP records (https://mcap.dev/spec) as the writer lays them out and the checker reads them back.

The file's magic, the record opcodes, the footer's size and the framing of a record and of a string:
what :mod:`terrain_mapping.bag.writer` and :mod:`terrain_mapping.bag.checks` share. Package-internal.
"""

from __future__ import annotations

import struct

__all__: list[str] = []

_MAGIC = b"\x89MCAP0\r\n"
_OP_HEADER, _OP_FOOTER, _OP_SCHEMA, _OP_CHANNEL, _OP_MESSAGE = 0x01, 0x02, 0x03, 0x04, 0x05
_OP_CHUNK, _OP_MESSAGE_INDEX, _OP_CHUNK_INDEX, _OP_STATISTICS = 0x06, 0x07, 0x08, 0x0B
_OP_METADATA, _OP_METADATA_INDEX, _OP_SUMMARY_OFFSET, _OP_DATA_END = 0x0C, 0x0D, 0x0E, 0x0F
#: Footer record: opcode, length 20, summary_start, summary_offset_start, summary_crc; then the magic.
_FOOTER_BYTES = 1 + 8 + 20


def _record(op: int, body: bytes) -> bytes:
    return struct.pack("<BQ", op, len(body)) + body


def _string(text: str) -> bytes:
    raw = text.encode()
    return struct.pack("<I", len(raw)) + raw
