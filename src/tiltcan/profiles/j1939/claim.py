"""Address claiming (J1939-81) without I/O: claims in, decisions and frames out.

States: CLAIMING (claim sent, waiting 250 ms before other traffic unless the
address is 0-127 or 248-253), CLAIMED, LOST (Cannot Claim sent: no traffic at
all but answering a Request for Address Claimed with Cannot Claim).
"""

from __future__ import annotations

import enum
import logging
from dataclasses import dataclass

from tiltcan.profiles.j1939.ids import GLOBAL, NULL, PGN_ADDRESS_CLAIMED, Name, can_id

log = logging.getLogger(__name__)

CLAIM_WAIT_S = 0.250  # J1939-81: no other traffic for 250 ms after a claim
CLAIM_PRIORITY = 6


class State(enum.Enum):
    CLAIMING = "claiming"
    CLAIMED = "claimed"
    LOST = "cannot claim"


@dataclass(frozen=True)
class Frame:
    t: float  # when it is to be sent (s)
    arbitration_id: int
    data: bytes


class AddressClaimer:
    """One NAME's address on one bus. ``on_lost``: 'next' or 'silent' (settings)."""

    def __init__(self, name: Name, preferred: int, on_lost: str, lo: int, hi: int) -> None:
        self.name = name
        self._name_int = int(name)
        self.preferred = preferred
        self.on_lost = on_lost
        self.lo, self.hi = min(lo, hi), max(lo, hi)
        self.address = preferred
        self.state = State.CLAIMING
        self.claimed_at = float("nan")
        self.taken: dict[int, int] = {}  # address -> NAME of every other node's claim seen
        self.events: list[str] = []  # what happened, for the log and the status line

    # -- queries ----------------------------------------------------------------
    def may_send(self, t: float) -> bool:
        """True when traffic other than address claims may go out from :attr:`address`."""
        if self.state is State.CLAIMED:
            return True
        if self.state is State.CLAIMING:
            if self.address < 128 or self.address >= 248 or t - self.claimed_at >= CLAIM_WAIT_S:
                self.state = State.CLAIMED
                self._say(f"address 0x{self.address:02X} ({self.address}) claimed")
                return True
        return False

    # -- actions ----------------------------------------------------------------
    def start(self, t: float) -> list[Frame]:
        return self._claim(t, self.preferred)

    def _claim(self, t: float, address: int) -> list[Frame]:
        self.address, self.state, self.claimed_at = address, State.CLAIMING, t
        return [self._claim_frame(t, address)]

    def _claim_frame(self, t: float, source: int) -> Frame:
        return Frame(t, can_id(CLAIM_PRIORITY, PGN_ADDRESS_CLAIMED, source, GLOBAL), self.name.to_bytes())

    def _cannot_claim(self, t: float) -> list[Frame]:
        # sent at once (J1939-81 allows a pseudo-random 0-153 ms delay when answering a Request: not modelled)
        self.state = State.LOST
        return [self._claim_frame(t, NULL)]

    def on_claim(self, t: float, source: int, data: bytes) -> list[Frame]:
        """Another node's Address Claimed (or Cannot Claim, from 254)."""
        if len(data) < 8:
            return []
        other = int.from_bytes(bytes(data[:8]), "little")
        if other == self._name_int:
            return []  # our own claim seen through a loopback
        if source == NULL:
            return []
        self.taken[source] = other
        if source != self.address or self.state is State.LOST:
            return []
        if other > self._name_int:  # we win: say so again, the other node must yield
            self._say(f"address 0x{source:02X} contended by NAME 0x{other:016X} (lower priority): claim repeated")
            return [self._claim_frame(t, self.address)]
        lost = self.address
        if self.on_lost == "next" and self.name.arbitrary_address_capable:
            free = self._free_address(lost)
            if free is not None:
                self._say(f"address 0x{lost:02X} lost to NAME 0x{other:016X}; claiming 0x{free:02X} ({free})")
                return self._claim(t, free)
        self._say(f"address 0x{lost:02X} lost to NAME 0x{other:016X}; cannot claim an address: "
                  f"J1939 output stopped")
        return self._cannot_claim(t)

    def on_request(self, t: float, dest: int) -> list[Frame]:
        """A Request for Address Claimed to ``dest`` (ours or global)."""
        if self.state is State.LOST:
            return self._cannot_claim(t) if dest == GLOBAL else []
        if dest not in (GLOBAL, self.address):
            return []
        return [self._claim_frame(t, self.address)]

    def _free_address(self, lost: int) -> int | None:
        span = self.hi - self.lo + 1
        start = lost + 1 if self.lo <= lost <= self.hi else self.lo
        for k in range(span):
            a = self.lo + (start - self.lo + k) % span
            if a != lost and a not in self.taken:
                return a
        return None

    def _say(self, what: str) -> None:
        level = logging.INFO if what.endswith("claimed") else logging.WARNING
        log.log(level, "J1939: %s", what)
        self.events.append(what)
