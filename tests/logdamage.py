"""Damage to an MCAP log for the tests and the reliability benchmark: where in a chunk a flipped byte is noticed by
zstd, or passes zstd and only the chunk's CRC can tell."""

from __future__ import annotations

import io
import zlib

import zstandard
from mcap.records import Chunk, ChunkIndex
from mcap.stream_reader import StreamReader


def compressed_span(data: bytes, ci: ChunkIndex) -> tuple[int, Chunk]:
    """The file offset of a chunk's compressed bytes, and the chunk."""
    raw = data[ci.chunk_start_offset:ci.chunk_start_offset + ci.chunk_length]
    chunk = next(iter(StreamReader(io.BytesIO(raw), skip_magic=True, emit_chunks=True).records))
    return ci.chunk_start_offset + ci.chunk_length - len(chunk.data), chunk


def find_flip(data: bytes, ci: ChunkIndex, zstd_notices: bool) -> int | None:
    """A byte of the chunk's compressed data whose flip zstd rejects (zstd_notices), or one it does not notice: the
    records come out the right size but wrong, and only the chunk's CRC can tell. None if there is none (an
    uncompressed chunk: its middle byte, where zstd cannot notice)."""
    start, chunk = compressed_span(data, ci)
    if chunk.compression != "zstd":
        return start + len(chunk.data) // 2 if not zstd_notices else None
    zstd = zstandard.ZstdDecompressor()
    for i in range(len(chunk.data) // 2, len(chunk.data)):
        bad = bytearray(chunk.data)
        bad[i] ^= 0x01
        try:
            out = zstd.decompress(bytes(bad), max_output_size=chunk.uncompressed_size)
        except zstandard.ZstdError:
            if zstd_notices:
                return start + i
            continue
        if not zstd_notices and len(out) == chunk.uncompressed_size and zlib.crc32(out) != chunk.uncompressed_crc:
            return start + i
    return None
