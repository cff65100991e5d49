"""The log loop: a recorded log through the pipeline, driven by the log's timestamps."""

from __future__ import annotations

from pathlib import Path
from typing import Callable, Iterable, Iterator

import can

from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from tiltcan.config import Settings
    from tiltcan.supervision.supervisor import SupervisionIO
from tiltcan.errors import LogFormatError
from tiltcan.logs.formats import FrameWriter, read_frames
from tiltcan.logs.report import ProcessReport
from tiltcan.pipeline import Pipeline


PROGRESS_EVERY = 4096  # input frames between two progress reports


def run_frames(
    pipeline: Pipeline,
    frames: Iterable[can.Message],
    on_input: Callable[[can.Message], None] | None = None,
) -> Iterator[can.Message]:
    """Feed ``frames`` in order, yielding every output frame due before each one.

    Outputs are emitted at their own scheduled times, in the input's time base; after
    the last input frame, the outputs due up to its timestamp are flushed.
    """
    last = None
    for msg in frames:
        t = msg.timestamp
        while pipeline.next_due() <= t:
            yield from pipeline.tick(pipeline.next_due())
        pipeline.feed(msg)
        last = t
        if on_input is not None:
            on_input(msg)
    if last is not None:
        while pipeline.next_due() <= last:
            yield from pipeline.tick(pipeline.next_due())


def process_log(
    source: Path | str,
    target: Path | str,
    settings: Settings,
    supervision: SupervisionIO | None = None,
    progress: Callable[[int], None] | None = None,
) -> ProcessReport:
    """Run the pipeline over the log ``source`` and write its outputs to ``target``.

    With ``supervision.enabled``, each update is computed at the tick that takes its
    window and applied there (``supervision``: the state file's hooks). ``progress`` (a
    progress bar's advance) is called with a number of input frames every few thousand
    frames.
    """
    pipeline = Pipeline(settings, supervision=supervision)
    report = ProcessReport()
    frames = read_frames(source)
    channel: list[object] = []
    count = [0]

    def seen(msg: can.Message) -> None:
        if report.first_time is None:
            report.first_time = msg.timestamp
            channel.append(msg.channel)
        report.last_time = msg.timestamp
        if progress is not None:
            count[0] += 1
            if count[0] == PROGRESS_EVERY:
                progress(count[0])
                count[0] = 0

    with FrameWriter(target) as writer:
        for out in run_frames(pipeline, frames, seen):
            if channel and channel[0] is not None:
                out.channel = channel[0]
            writer.write(out)
    if report.first_time is None:
        raise LogFormatError(f"input log {source}: no CAN frames in it (empty, or not a {Path(source).suffix} log)")
    report.frames_in = pipeline.counters.frames_in
    report.frames_out = writer.frames
    report.counters = pipeline.counters.as_dict()
    report.reasons = dict(sorted(pipeline.reasons.items()))
    sup = pipeline.supervisor
    if sup is not None:
        report.counters.update({"supervision_windows": sup.windows, "supervision_updates": sup.updates,
                                "supervision_rejected": sup.rejected, "supervision_failures": sup.failures})
    return report
