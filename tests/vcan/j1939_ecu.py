"""A J1939 ECU on the kernel's J1939 stack (a real protocol peer in its own process).

    python j1939_ecu.py CAN request OUT.json    # Requests to tiltcan (0xE2) from 0x21: SSI2, an unknown PGN
    python j1939_ecu.py CAN contend NAME_HEX ADDR  # claim ADDR with NAME (lower NAME = higher priority)
"""

from __future__ import annotations

import json
import socket
import sys
import time

REQUEST, ACK, CLAIM, SSI2, UNKNOWN = 0xEA00, 0xE800, 0xEE00, 0xF029, 0xFEEE  # 65262: engine temperature
ME, TILTCAN = 0x21, 0xE2


def _socket(ifname: str, name: int, addr: int) -> socket.socket:
    s = socket.socket(socket.PF_CAN, socket.SOCK_DGRAM, socket.CAN_J1939)
    s.setsockopt(socket.SOL_SOCKET, socket.SO_BROADCAST, 1)
    s.bind((ifname, name, socket.J1939_NO_PGN, addr))
    return s


def _wait(s: socket.socket, want_pgn: int, seconds: float) -> tuple[bytes, int, float] | None:
    end = time.monotonic() + seconds
    while (left := end - time.monotonic()) > 0:
        s.settimeout(left)
        try:
            data, (_, _, pgn, addr) = s.recvfrom(1785)
        except socket.timeout:
            return None
        if pgn == want_pgn:
            return data, addr, time.monotonic()
    return None


def request(ifname: str, out: str) -> None:
    s = _socket(ifname, socket.J1939_NO_NAME, ME)
    res: dict[str, object] = {}
    # drain what is queued, then ask tiltcan for SSI2 and time the answer
    _wait(s, -1, 0.05)
    t0 = time.monotonic()
    s.sendto(SSI2.to_bytes(3, "little"), (ifname, socket.J1939_NO_NAME, REQUEST, TILTCAN))
    got = _wait(s, SSI2, 1.0)
    res["ssi2"] = None if got is None else {"data": got[0].hex(), "from": got[1], "after_s": got[2] - t0}
    s.sendto(UNKNOWN.to_bytes(3, "little"), (ifname, socket.J1939_NO_NAME, REQUEST, TILTCAN))
    got = _wait(s, ACK, 1.0)
    res["nack"] = None if got is None else {"data": got[0].hex(), "from": got[1]}
    s.sendto(UNKNOWN.to_bytes(3, "little"), (ifname, socket.J1939_NO_NAME, REQUEST, 0xFF))
    got = _wait(s, ACK, 0.5)
    res["global_unknown"] = None if got is None else got[0].hex()
    with open(out, "w") as f:
        json.dump(res, f)


def contend(ifname: str, name_hex: str, addr: int) -> None:
    name = int(name_hex, 16)
    s = _socket(ifname, name, addr)
    s.sendto(name.to_bytes(8, "little"), (ifname, socket.J1939_NO_NAME, CLAIM, 0xFF))
    time.sleep(0.3)


if __name__ == "__main__":
    if sys.argv[2] == "request":
        request(sys.argv[1], sys.argv[3])
    else:
        contend(sys.argv[1], sys.argv[3], int(sys.argv[4], 0))
