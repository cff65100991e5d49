"""What ``tiltcan evaluate`` scores: an output log, or an input log run through the pipeline first.

An *input* log (sensor frames only, e.g. ``tiltcan simulate``'s ``sim.log``) is run
through the same pipeline as ``tiltcan process`` (in memory); its reference is the
truth sidecar beside it (``sim.log.truth.npz``) when there is one, else its own
PotAngle frames. An *output* log (tiltcan's frames) is decoded as it is and needs
``--truth`` or ``--inputs``.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Callable, Iterable, Iterator

import can

from tiltcan.errors import LogFormatError
from tiltcan.evaluation.scoring import ANGLE_SIGNALS, Series, decode_outputs, load_truth, pot_reference
from tiltcan.logs import read_frames, run_frames
from tiltcan.offline.readback import ARRAY_SUFFIXES
from tiltcan.wire import Codec

if TYPE_CHECKING:
    from tiltcan.config import Settings

SNIFF_FRAMES = 5000  # frames looked at to tell an input log from an output log


@dataclass(frozen=True)
class Evaluated:
    """Decoded output series, the reference they are scored against, and where both came from."""

    series: dict[str, Series]
    e2e_failures: int
    reference: Series
    reference_name: str
    processed: bool  # the log was an input log, run through the pipeline here
    inputs: Path | None = None  # the input log, when known (for PotAngle in figures)


def _sender(codec: Codec, msg: can.Message) -> str | None:
    message = codec.message_by_id(msg.arbitration_id)
    if message is None or msg.is_extended_id or not message.senders:
        return None
    return message.senders[0]


def is_input_log(path: Path, codec: Codec | None = None) -> bool:
    """True when the log's first frames are sensor inputs and none is tiltcan's."""
    codec = codec or Codec()
    senders = {_sender(codec, m) for m in itertools.islice(read_frames(path), SNIFF_FRAMES)}
    senders.discard(None)
    if not senders:
        raise LogFormatError(f"log {path}: no frame of the DBC in its first {SNIFF_FRAMES} frames")
    return "TILTCAN" not in senders


def beside_truth(log: Path) -> Path:
    return log.with_name(log.name + ".truth.npz")


def load(
    log: Path,
    settings: "Settings",
    truth: Path | None = None,
    inputs: Path | None = None,
    wrap: Callable[[Iterable[can.Message], str], Iterator[can.Message]] = lambda frames, what: iter(frames),
) -> Evaluated:
    """Decode (and if needed process) ``log``; ``wrap`` adds a progress bar around a frame stream."""
    from tiltcan.vehicle.wiring import wiring

    codec = Codec(ids=wiring(settings).moved)  # tiltcan's IDs in use: a car's own are not tiltcan's
    if is_input_log(log, codec):
        from tiltcan.pipeline import Pipeline

        if inputs is not None:
            raise LogFormatError(f"log {log} is an input log: it is its own --inputs; give --truth or nothing")
        if truth is None and beside_truth(log).exists():
            truth = beside_truth(log)
        if truth is not None:
            reference, name = load_truth(truth), str(truth)
        else:
            try:
                reference, name = pot_reference(read_frames(log), codec), f"{log} (PotAngle)"
            except LogFormatError as exc:
                raise LogFormatError(f"input log {log}: no {beside_truth(log).name} beside it and {exc}") from exc
        outputs = run_frames(Pipeline(settings), wrap(read_frames(log), f"running the pipeline over {log.name}"))
        series, bad = decode_outputs(outputs, codec, ANGLE_SIGNALS)
        return Evaluated(series, bad, reference, name, True, log)
    if truth is None and inputs is None:
        raise LogFormatError(f"output log {log}: give --truth FILE (*.truth.npz) or --inputs IN (a log with PotAngle)")
    reference = load_truth(truth) if truth is not None else _pot(inputs, codec, settings)  # type: ignore[arg-type]
    got = _arrays(log, codec, settings, lambda chunks: wrap(chunks, f"decoding {log.name} (chunks)"))
    series, bad = got if got is not None else decode_outputs(wrap(read_frames(log), f"decoding {log.name}"), codec,
                                                             ANGLE_SIGNALS)
    name = str(truth) if truth is not None else f"{inputs} (PotAngle)"
    return Evaluated(series, bad, reference, name, False, inputs)


def _table(settings: "Settings"):  # type: ignore[no-untyped-def]
    from tiltcan.vehicle.wiring import wiring
    from tiltcan.wire.table import load_table

    return load_table().with_ids(wiring(settings).moved)


def _arrays(log: Path, codec: Codec, settings: "Settings",
            wrap: Callable[[Iterator], Iterator]) -> "tuple[dict[str, Series], int] | None":
    """The scored outputs of a candump or BLF log through the chunked numpy readers (the same
    series and E2E count as decode_outputs, in bounded memory); None for other formats."""
    if log.suffix.lower() not in ARRAY_SUFFIXES or not log.is_file():
        return None
    from tiltcan.offline.readback import output_series

    table = _table(settings)
    names = [m.name for m in codec.db.messages if m.senders and m.senders[0] == "TILTCAN"]
    return output_series(log, [table.message(n) for n in names], frozenset(ANGLE_SIGNALS), wrap)


def _pot(inputs: Path, codec: Codec, settings: "Settings") -> Series:
    if inputs.suffix.lower() not in ARRAY_SUFFIXES or not inputs.is_file():
        return pot_reference(read_frames(inputs), codec)
    from tiltcan.offline.readback import pot_series

    ref = pot_series(inputs, _table(settings).message("PotAngle"))
    if ref.t.size < 2:
        raise LogFormatError("input log has no PotAngle frames to use as the reference")
    return ref
