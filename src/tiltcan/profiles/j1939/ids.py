"""J1939-21 identifiers and NAME (J1939-81): the 29-bit CAN ID and the 64-bit NAME."""

from __future__ import annotations

from dataclasses import dataclass

GLOBAL = 0xFF  # destination: every node
NULL = 0xFE  # source of Cannot Claim Address

PGN_REQUEST = 59904  # 0xEA00
PGN_ACK = 59392  # 0xE800 (Acknowledgment: ACK/NACK)
PGN_ADDRESS_CLAIMED = 60928  # 0xEE00
PGN_TP_CM = 60416  # 0xEC00 (transport protocol, connection management)
PGN_TP_DT = 60160  # 0xEB00 (transport protocol, data transfer)
PGN_SSI2 = 61481  # 0xF029 slope sensor information 2
PGN_ARI = 61482  # 0xF02A angular rate information
PGN_DM1 = 65226  # 0xFECA active diagnostic trouble codes


def is_pdu1(pgn: int) -> bool:
    """PDU1 (PF < 240): the PS byte is a destination address."""
    return (pgn >> 8) & 0xFF < 240


def can_id(priority: int, pgn: int, source: int, dest: int = GLOBAL) -> int:
    """The 29-bit identifier of ``pgn`` from ``source`` (to ``dest`` if PDU1)."""
    pgn &= 0x3FFFF
    if is_pdu1(pgn):
        pgn = (pgn & 0x3FF00) | dest
    return ((priority & 7) << 26) | (pgn << 8) | (source & 0xFF)


@dataclass(frozen=True)
class Parsed:
    priority: int
    pgn: int  # PDU1: the PS byte cleared
    source: int
    dest: int  # GLOBAL for PDU2


def parse_id(cid: int) -> Parsed:
    pf, ps = (cid >> 16) & 0xFF, (cid >> 8) & 0xFF
    dp = (cid >> 24) & 0x3
    if pf < 240:
        return Parsed((cid >> 26) & 7, (dp << 16) | (pf << 8), cid & 0xFF, ps)
    return Parsed((cid >> 26) & 7, (dp << 16) | (pf << 8) | ps, cid & 0xFF, GLOBAL)


@dataclass(frozen=True)
class Name:
    """The 64-bit NAME; a lower value wins address contention (J1939-81)."""

    identity_number: int = 0  # 21 bits
    manufacturer_code: int = 0  # 11 bits
    ecu_instance: int = 0  # 3 bits
    function_instance: int = 0  # 5 bits
    function: int = 0  # 8 bits
    vehicle_system: int = 0  # 7 bits (after 1 reserved bit)
    vehicle_system_instance: int = 0  # 4 bits
    industry_group: int = 0  # 3 bits
    arbitrary_address_capable: bool = True  # 1 bit

    def __int__(self) -> int:
        return (self.identity_number & 0x1FFFFF
                | (self.manufacturer_code & 0x7FF) << 21
                | (self.ecu_instance & 0x7) << 32
                | (self.function_instance & 0x1F) << 35
                | (self.function & 0xFF) << 40
                | (self.vehicle_system & 0x7F) << 49
                | (self.vehicle_system_instance & 0xF) << 56
                | (self.industry_group & 0x7) << 60
                | int(bool(self.arbitrary_address_capable)) << 63)

    def to_bytes(self) -> bytes:
        """As sent in the Address Claimed PGN: little-endian."""
        return int(self).to_bytes(8, "little")
