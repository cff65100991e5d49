"""The DBC as plain data: what the batch engine needs of it, without importing cantools.

Importing python-can and cantools costs about 0.2 s of CPU, most of a short
``tiltcan process`` run. The batch engine needs only the DBC's numbers (IDs, lengths,
cycle times, each signal's bits, scaling, range and SNA value), so those are
*generated from the DBC by cantools* into ``tiltcan_dbc.json`` next to this module
(``make wire-table``; tests/wire/test_table.py regenerates it through cantools and
checks it is the shipped file). At run time :func:`load_table` reads that file when the
DBC in use has the SHA-256 it was generated from, and otherwise builds the same table
from the DBC through cantools (:func:`from_database`): an edited DBC is never read
through a stale table.

There is no second, hand-written copy of any layout: every number here is cantools'.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any, Mapping

if TYPE_CHECKING:
    import cantools.database

GENERATED = Path(__file__).resolve().with_name("tiltcan_dbc.json")
FORMAT = 1  # bump when the table's fields change


@dataclass(frozen=True, slots=True)
class SignalSpec:
    """One signal as cantools reads it; ``conversion`` is the kind of cantools conversion."""

    name: str
    start: int
    length: int
    byte_order: str        # "little_endian" | "big_endian"
    is_signed: bool
    is_float: bool
    conversion: str        # "identity" | "linear_integer" | "linear" (cantools' class, choices aside)
    scale: float
    offset: float
    minimum: float         # -inf when the DBC gives none
    maximum: float         # +inf when the DBC gives none
    sna_raw: int | None    # the raw value named SNA in the signal's value table
    sna: float | None      # its physical value (cantools' raw_to_scaled)

    def scaled(self, raw: Any) -> Any:
        """cantools' raw_to_scaled (numeric part), on a number or a numpy array."""
        if self.conversion == "identity":
            return raw
        return raw * self.scale + self.offset


@dataclass(frozen=True, slots=True)
class MessageSpec:
    name: str
    frame_id: int
    length: int
    cycle_time: int | None  # ms (GenMsgCycleTime)
    is_extended_frame: bool
    is_multiplexed: bool
    signals: tuple[SignalSpec, ...]

    def e2e_names(self) -> tuple[str | None, str | None]:
        """(CRC signal, counter signal) by the contract's naming, None where absent."""
        names = {s.name for s in self.signals}
        crc, counter = f"{self.name}Crc", f"{self.name}Counter"
        return (crc if crc in names else None, counter if counter in names else None)


@dataclass(frozen=True)
class WireTable:
    """Every message of one DBC, in the DBC's order, and where the numbers came from."""

    dbc_sha256: str
    messages: tuple[MessageSpec, ...]
    source: str = ""  # "generated" (the shipped file) or "cantools" (built at run time)

    def __post_init__(self) -> None:
        object.__setattr__(self, "_by_name", {m.name: m for m in self.messages})

    def message(self, name: str) -> MessageSpec:
        try:
            return self._by_name[name]  # type: ignore[attr-defined, no-any-return]
        except KeyError as exc:
            from tiltcan.errors import DatabaseError

            raise DatabaseError(f"DBC has no message {name}") from exc

    def with_ids(self, ids: "Mapping[str, int]") -> "WireTable":
        """The same table with tiltcan's IDs moved (``[ids]``: message name -> ID)."""
        if not ids:
            return self
        from dataclasses import replace

        return WireTable(self.dbc_sha256, tuple(replace(m, frame_id=ids[m.name]) if m.name in ids else m
                                                for m in self.messages), self.source)

    def as_json(self) -> dict[str, Any]:
        return {"format": FORMAT, "dbc_sha256": self.dbc_sha256,
                "messages": [_message_json(m) for m in self.messages]}


def _message_json(m: MessageSpec) -> dict[str, Any]:
    out: dict[str, Any] = {k: getattr(m, k) for k in ("name", "frame_id", "length", "cycle_time",
                                                       "is_extended_frame", "is_multiplexed")}
    out["signals"] = [{k: getattr(s, k) for k in SignalSpec.__slots__} for s in m.signals]  # type: ignore[attr-defined]
    return out


def sha256_of(path: Path) -> str:
    # Start-up of ``tiltcan process``: importing hashlib loads OpenSSL (~3 ms); CPython's own
    # SHA-256 module, the one hashlib itself falls back to, gives the same digest without it.
    # tests/wire/test_table.py checks the digest against hashlib's.
    try:
        from _sha256 import sha256  # CPython 3.11
    except ImportError:
        try:
            from _sha2 import sha256  # type: ignore[no-redef]  # CPython 3.12+
        except ImportError:  # another interpreter
            from hashlib import sha256  # type: ignore[no-redef]
    return sha256(path.read_bytes()).hexdigest()


def _conversion_kind(conversion: object) -> tuple[str, float, float]:
    from cantools.database.conversion import IdentityConversion, LinearIntegerConversion, NamedSignalConversion

    base = conversion._conversion if isinstance(conversion, NamedSignalConversion) else conversion  # noqa: SLF001
    if isinstance(base, IdentityConversion):
        return "identity", 1, 0
    kind = "linear_integer" if isinstance(base, LinearIntegerConversion) else "linear"
    return kind, base.scale, base.offset  # type: ignore[attr-defined]


def _signal(s: Any) -> SignalSpec:
    from tiltcan.wire import contract

    sna_raw = sna = None
    for raw, label in (s.choices or {}).items():
        if str(label) == contract.SNA:
            sna_raw = int(raw)
            sna = s.conversion.raw_to_scaled(raw, decode_choices=False)
            break
    kind, scale, offset = _conversion_kind(s.conversion)
    return SignalSpec(
        s.name, int(s.start), int(s.length), str(s.byte_order), bool(s.is_signed), bool(s.is_float),
        kind, scale, offset,
        -math.inf if s.minimum is None else float(s.minimum),
        math.inf if s.maximum is None else float(s.maximum),
        sna_raw, sna,
    )


def from_database(db: "cantools.database.Database", dbc_sha256: str, source: str = "cantools") -> WireTable:
    """The table of a database cantools has loaded (and :func:`load_database` has checked)."""
    messages = tuple(
        MessageSpec(m.name, int(m.frame_id), int(m.length), m.cycle_time, bool(m.is_extended_frame),
                    bool(m.is_multiplexed()), tuple(_signal(s) for s in m.signals))
        for m in db.messages
    )
    return WireTable(dbc_sha256, messages, source)


def generate(dbc: Path) -> dict[str, Any]:
    """The shipped file's content for ``dbc``, through cantools (``make wire-table``)."""
    from tiltcan.wire.codec import load_database

    return from_database(load_database(dbc), sha256_of(dbc), "generated").as_json()


def render(dbc: Path) -> str:
    return json.dumps(generate(dbc), indent=1) + "\n"


def _from_json(doc: dict[str, Any], source: str) -> WireTable:
    messages = tuple(
        MessageSpec(m["name"], m["frame_id"], m["length"], m["cycle_time"], m["is_extended_frame"],
                    m["is_multiplexed"], tuple(SignalSpec(**s) for s in m["signals"]))
        for m in doc["messages"]
    )
    return WireTable(doc["dbc_sha256"], messages, source)


def _generated(sha: str) -> WireTable | None:
    try:
        doc = json.loads(GENERATED.read_text())
    except (OSError, ValueError):
        return None
    if not isinstance(doc, dict) or doc.get("format") != FORMAT or doc.get("dbc_sha256") != sha:
        return None
    return _from_json(doc, "generated")


_LOADED: dict[tuple[str, int, int], WireTable] = {}  # per process: (path, size, mtime) -> table


def load_table(dbc: Path | str | None = None) -> WireTable:
    """The DBC's table: the generated file when its hash matches, else through cantools
    (kept per process while the file's size and modification time stay the same)."""
    from tiltcan.errors import DatabaseError
    from tiltcan.resources import dbc_path

    path = Path(dbc) if dbc is not None else dbc_path()
    try:
        st = path.stat()
        key = (str(path), st.st_size, st.st_mtime_ns)
        if key in _LOADED:
            return _LOADED[key]
        sha = sha256_of(path)
    except FileNotFoundError as exc:
        raise DatabaseError(f"DBC {path}: no such file") from exc
    except OSError as exc:
        raise DatabaseError(f"DBC {path}: cannot read: {exc.strerror or exc}") from exc
    table = _generated(sha)
    if table is None:
        from tiltcan.wire.codec import load_database

        table = from_database(load_database(path), sha)
    _LOADED[key] = table
    return table


def main(argv: list[str] | None = None) -> int:
    """``python -m tiltcan.wire.table [DBC]``: write the generated table for the shipped DBC."""
    import sys

    from tiltcan.resources import dbc_path

    args = sys.argv[1:] if argv is None else argv
    dbc = Path(args[0]) if args else dbc_path()
    GENERATED.write_text(render(dbc))
    print(f"wrote {GENERATED} from {dbc}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
