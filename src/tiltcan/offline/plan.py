"""What the batch engine takes from the pipeline's configuration, without building one.

A :class:`tiltcan.pipeline.Pipeline` brings the codec (cantools, python-can), the
estimator bank and live supervision: about 0.1 s of imports a ``process`` run over arrays
does not use. :class:`BatchPlan` holds the same configuration the batch engine reads (the
output schedule with its periods and priorities, the input store, each estimator's
inputs, the counters), built from the DBC's table (:mod:`tiltcan.wire.table`) by the
pipeline's rules (:mod:`tiltcan.pipeline.tables`). tests/logs/test_plan.py
holds the two side by side over several settings.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from tiltcan.pipeline.diagnostics import Counters
from tiltcan.pipeline.inputs import InputStore
from tiltcan.pipeline.schedule import OutputSchedule
from tiltcan.pipeline.tables import ALGORITHM_SIGNALS, USED_INPUTS, output_periods
from tiltcan.wire.table import MessageSpec, WireTable, load_table

if TYPE_CHECKING:
    from tiltcan.config import Settings
    from tiltcan.wire.table import SignalSpec


# Per output signal: (name, minimum, maximum, sent for nan/inf is SNA)
Clamp = tuple[str, float, float, bool]


class BatchPlan:
    """The configuration of one batch run: schedule, inputs, roles, counters, wire table."""

    def __init__(self, settings: "Settings", table: WireTable | None = None) -> None:
        from tiltcan.estimation import requires

        from tiltcan.vehicle.wiring import wiring

        wired = wiring(settings)
        self.table = (table if table is not None else load_table()).with_ids(wired.moved)
        self.input_map = wired.input_map.fresh()
        self.settings = settings
        self.counters = Counters()
        self.inputs = InputStore(settings.inputs)
        self.schedule = OutputSchedule(output_periods(self.table.messages, settings.outputs),
                                       {m.name: m.frame_id for m in self.table.messages})
        self.requires = {name: requires(name, settings.estimation) for name in ALGORITHM_SIGNALS.values()}
        self.needed = requires(settings.estimation.primary, settings.estimation)
        self.optional = USED_INPUTS - self.needed

    def message(self, name: str) -> MessageSpec:
        return self.table.message(name)

    @staticmethod
    def checked(message: MessageSpec) -> tuple["SignalSpec", ...]:
        """The signals range-checked on decode: all but the E2E header (Codec._checked)."""
        e2e = message.e2e_names()
        return tuple(s for s in message.signals if s.name not in e2e)

    @staticmethod
    def clamps(message: MessageSpec) -> tuple[Clamp, ...]:
        """Codec._encoders' clamps: nan/inf go out as SNA where the signal has one."""
        return tuple((s.name, s.minimum, s.maximum, s.sna_raw is not None) for s in message.signals)
