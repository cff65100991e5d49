"""Payloads of the PGNs tiltcan sends (J1939-71, -73, -21), as bytes.

SSI2 (PGN 61481): bytes 1-3 pitch, 4-6 roll (SPN 3318/3319: 1/32768 deg/bit, -250 deg
offset, 0xFFFFFF not available), byte 7 two bits each: pitch compensation, pitch
figure of merit, roll compensation, roll figure of merit (SPN 3320-3323), byte 8
measurement latency (SPN 3324, 0.5 ms/bit). ARI (PGN 61482): pitch, roll, yaw rate
2 bytes each (1/128 deg/s/bit, -250 offset), byte 7 their figures of merit, byte 8 latency.
"""

from __future__ import annotations

import math

ANGLE_RES = 1.0 / 32768.0  # deg/bit
ANGLE_OFFSET = -250.0
ANGLE_MAX_RAW = 0xFAFFFF  # 3 bytes: values above are error/not available
RATE_RES = 1.0 / 128.0  # deg/s/bit
RATE_OFFSET = -250.0
RATE_MAX_RAW = 0xFAFF
LATENCY_RES_S = 0.0005
LATENCY_MAX_RAW = 250

FOM_OK, FOM_DEGRADED, FOM_ERROR, FOM_NA = 0, 1, 2, 3
COMP_OFF, COMP_ON, COMP_ERROR, COMP_NA = 0, 1, 2, 3
NOT_AVAILABLE_3 = b"\xff\xff\xff"


def _raw(value: float, res: float, offset: float, hi: int) -> int | None:
    if not math.isfinite(value):
        return None
    raw = round((value - offset) / res)
    return raw if 0 <= raw <= hi else None


def latency_byte(latency_s: float) -> int:
    if not math.isfinite(latency_s) or latency_s < 0:
        return 0xFF
    return min(LATENCY_MAX_RAW, round(latency_s / LATENCY_RES_S))


def ssi2(pitch: float, roll: float, fom_pitch: int, fom_roll: int, latency_s: float) -> bytes:
    """SSI2 payload; a non-finite or out-of-range angle is sent as not available (FOM 3)."""
    out = bytearray()
    states = []
    for angle, fom in ((pitch, fom_pitch), (roll, fom_roll)):
        raw = _raw(angle, ANGLE_RES, ANGLE_OFFSET, ANGLE_MAX_RAW) if fom != FOM_NA else None
        if raw is None:
            out += NOT_AVAILABLE_3
            states.append((COMP_NA, FOM_NA))
        else:
            out += raw.to_bytes(3, "little")
            states.append((COMP_ON, fom))
    (cp, fp), (cr, fr) = states
    out.append(cp | fp << 2 | cr << 4 | fr << 6)
    out.append(latency_byte(latency_s))
    return bytes(out)


def ari(pitch_rate: float, roll_rate: float, fom_pitch: int, fom_roll: int, latency_s: float) -> bytes:
    out = bytearray()
    foms = []
    for rate, fom in ((pitch_rate, fom_pitch), (roll_rate, fom_roll)):
        raw = _raw(rate, RATE_RES, RATE_OFFSET, RATE_MAX_RAW) if fom != FOM_NA else None
        out += b"\xff\xff" if raw is None else raw.to_bytes(2, "little")
        foms.append(FOM_NA if raw is None else fom)
    out += b"\xff\xff"  # yaw rate: not measured
    out.append(foms[0] | foms[1] << 2 | FOM_NA << 4 | 0xC0)
    out.append(latency_byte(latency_s))
    return bytes(out)


# -- DM1 (J1939-73): lamps, then 4-byte DTCs (SPN 19 bits, FMI 5, conversion method 0, occurrences 7)
LAMP_AMBER_ON = 0x04  # byte 1 bits 4-3 = 01: amber warning lamp on
FLASH_NONE = 0xFF


def dtc(spn: int, fmi: int, occurrences: int) -> bytes:
    oc = min(max(occurrences, 1), 126)
    return bytes((spn & 0xFF, (spn >> 8) & 0xFF, ((spn >> 11) & 0xE0) | (fmi & 0x1F), oc & 0x7F))


def dm1(dtcs: list[bytes]) -> bytes:
    """DM1 payload: no active fault is lamps off and a zero DTC (8 bytes); more than one DTC needs BAM."""
    if not dtcs:
        return bytes((0x00, FLASH_NONE, 0, 0, 0, 0, 0xFF, 0xFF))
    body = bytes((LAMP_AMBER_ON, FLASH_NONE)) + b"".join(dtcs)
    return body + b"\xff" * (8 - len(body)) if len(body) < 8 else body


# -- transport protocol, broadcast (J1939-21 BAM): for payloads over 8 bytes
TP_BAM = 32
BAM_GAP_S = 0.050  # 50 to 200 ms between packets


def bam(pgn: int, payload: bytes) -> tuple[bytes, list[bytes]]:
    """(TP.CM_BAM payload, TP.DT payloads) for ``payload``."""
    n = (len(payload) + 6) // 7
    cm = bytes((TP_BAM, len(payload) & 0xFF, len(payload) >> 8, n, 0xFF,
                pgn & 0xFF, (pgn >> 8) & 0xFF, (pgn >> 16) & 0xFF))
    dts = []
    for i in range(n):
        chunk = payload[7 * i:7 * i + 7]
        dts.append(bytes((i + 1,)) + chunk + b"\xff" * (7 - len(chunk)))
    return cm, dts


# -- Acknowledgment (J1939-21): control byte 1 = NACK; to global, the requester in byte 5
ACK_NACK = 1


def nack(pgn: int, requester: int) -> bytes:
    return bytes((ACK_NACK, 0xFF, 0xFF, 0xFF, requester & 0xFF, pgn & 0xFF, (pgn >> 8) & 0xFF, (pgn >> 16) & 0xFF))
