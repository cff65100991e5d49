"""What the monitor shows of the J1939 and CANopen profiles (issue 22): decoded, per node.

J1939 frames are decoded with the shipped J1939 DBC by PGN (any source address);
CANopen frames by their predefined COB-IDs: heartbeat (NMT state), TPDO1 (the slope in
0x6000 units), EMCY (error code and register).
"""

from __future__ import annotations

import can

from tiltcan.profiles.j1939.ids import NULL, PGN_ADDRESS_CLAIMED, PGN_DM1, PGN_SSI2, parse_id

NMT_STATES = {0: "BOOT", 4: "STOPPED", 5: "OPERATIONAL", 127: "PRE-OPERATIONAL"}


class ProfileWatch:
    def __init__(self) -> None:
        self._db = None
        self.ssi2: dict[int, dict[str, object]] = {}  # source address -> last decoded SSI2
        self.dm1: dict[int, str] = {}
        self.claims: dict[int, str] = {}  # source address -> NAME hex ("cannot claim" from 254)
        self.nodes: dict[int, dict[str, object]] = {}  # CANopen node-ID -> state, slope, emcy

    def _database(self):
        if self._db is None:
            import cantools

            from tiltcan.resources import j1939_dbc_path

            self._db = cantools.database.load_file(str(j1939_dbc_path()), frame_id_mask=0x3FFFF00)
        return self._db

    def feed(self, msg: can.Message) -> bool:
        """True when ``msg`` is a profile frame (then it is counted here, not as unknown)."""
        data = bytes(msg.data)
        if msg.is_extended_id:
            p = parse_id(msg.arbitration_id)
            if p.pgn == PGN_ADDRESS_CLAIMED and len(data) == 8:
                self.claims[p.source] = int.from_bytes(data, "little").to_bytes(8, "big").hex()
                return True
            if p.pgn == PGN_SSI2 and len(data) == 8:
                self.ssi2[p.source] = self._database().get_message_by_name("SSI2").decode(data)
                return True
            if p.pgn == PGN_DM1 and len(data) == 8:
                self.dm1[p.source] = "none" if data[0] & 0x0C == 0 else \
                    f"SPN {data[2] | data[3] << 8 | (data[4] >> 5) << 16} FMI {data[4] & 0x1F}"
                return True
            return False
        cid = msg.arbitration_id
        if 0x701 <= cid <= 0x77F and len(data) == 1:
            self.nodes.setdefault(cid - 0x700, {})["state"] = NMT_STATES.get(data[0] & 0x7F, f"0x{data[0]:02X}")
            return True
        if 0x181 <= cid <= 0x1FF and len(data) >= 2:
            self.nodes.setdefault(cid - 0x180, {})["slope"] = int.from_bytes(data[:2], "little", signed=True)
            return True
        if 0x081 <= cid <= 0x0FF and len(data) == 8:
            self.nodes.setdefault(cid - 0x80, {})["emcy"] = f"0x{int.from_bytes(data[:2], 'little'):04X}"
            return True
        return False

    def summary(self) -> tuple[str, ...]:
        out = []
        for sa, v in sorted(self.ssi2.items()):
            out.append(f"J1939[{sa:02X}] SSI2 roll={v['RollExtRange']!s:.8} pitch={v['PitchExtRange']!s:.8} "
                       f"FOM={v['RollFigureOfMerit']}/{v['PitchFigureOfMerit']} DM1={self.dm1.get(sa, '-')}")
        if NULL in self.claims:
            out.append(f"J1939 cannot-claim NAME {self.claims[NULL]}")
        for nid, v in sorted(self.nodes.items()):
            out.append(f"CANopen[{nid}] {v.get('state', '?')} TPDO1={v.get('slope', '-')} EMCY={v.get('emcy', '-')}")
        return tuple(out)
