#!/usr/bin/env python3
"""Writes seed inputs for the fuzz targets (valid traces and frame streams), so the fuzzer
starts past the header checksum instead of having to guess a CRC-32. Run from core/fuzz."""
import os, struct, zlib, math

def rec(tag, payload):
    body = bytes([tag, len(payload)]) + payload
    return body + struct.pack('<I', zlib.crc32(body))

def trace(n, end=True):
    cfg = struct.pack('<Q3f4I4fI', 1, 0.02, 0.02, 0.1, 720, 1000, 60, 5, 0.05, 50.0, 0.349, 0.0349, 25)
    head = b'RLVRTRC1' + struct.pack('<HHB', 1, 146, 3) + cfg
    out = head + struct.pack('<I', zlib.crc32(head))
    for i in range(n):
        if i % 256 == 0:
            out += rec(ord('S'), b'RLVRSYNC' + struct.pack('<I', i))
        theta = 0xFFFFFFFF if i % 7 == 3 else struct.unpack('<I', struct.pack('<f', i * 1e-3))[0]
        out += rec(ord('T'), struct.pack('<IQ3fBBIQ', i, i * 20000, -9.81, 0.1, 0.2, 1 if i % 7 == 3 else 0, 0, theta, i))
    if end:
        out += rec(ord('E'), struct.pack('<QIQ', n, n, 42))
    return out

def frames(n):
    out = b''
    for i in range(n):
        a = i * 0.05
        out += struct.pack('<I3f', i if i % 11 else i + 3, math.cos(a) * 9.81, math.sin(a) * 9.81, 0.3 + (i % 5) * 1e-3)
    return out

for d in ('corpus/trace_reader', 'corpus/tick'):
    os.makedirs(d, exist_ok=True)
open('corpus/trace_reader/seed-20', 'wb').write(trace(20))
open('corpus/trace_reader/seed-3-noend', 'wb').write(trace(3, end=False))
open('corpus/tick/seed-turning-head', 'wb').write(frames(200))
