"""The batch engine's configuration (BatchPlan, from the DBC's table) against the Pipeline's."""

from __future__ import annotations

import pytest

from tiltcan.config import load_settings
from tiltcan.errors import DatabaseError
from tiltcan.offline.plan import BatchPlan
from tiltcan.pipeline import Pipeline
from tiltcan.wire.table import load_table

VARIANTS = [
    {},
    {"outputs.estimate_cycle_ms": 20, "outputs.diag_cycle_ms": 250},
    {"outputs.algorithms_cycle_ms": 5, "outputs.params_cycle_ms": 1000},
    {"estimation.primary": "alg2"},
    {"estimation.primary": "accel"},
    {"estimation.primary": "kalman"},
    {"estimation.primary": "kalman", "estimation.kalman.measurement": "accel"},
    {"estimation.kalman.measurement": "accel"},
    {"inputs.gyro.deadline_s": 0.5, "inputs.default_deadline_s": 2.0},
]


@pytest.mark.parametrize("overrides", VARIANTS, ids=lambda o: ",".join(o) or "defaults")
def test_plan_is_the_pipelines_configuration(overrides):
    settings = load_settings(overrides=overrides)
    plan, pipe = BatchPlan(settings), Pipeline(settings)
    assert [(s.name, s.period) for s in plan.schedule.slots] == [(s.name, s.period) for s in pipe.schedule.slots]
    assert plan.schedule.priority == pipe.schedule.priority
    assert (plan.needed, plan.optional, plan.requires) == (pipe._needed, pipe._optional, pipe._requires)
    assert {n: (s.settings, s.default_deadline) for n, s in plan.inputs.inputs.items()} == \
        {n: (s.settings, s.default_deadline) for n, s in pipe.inputs.inputs.items()}
    assert plan.counters == pipe.counters
    for name, (message, crc, counter, clamps) in pipe.codec._encoders.items():
        spec = plan.message(name)
        assert spec.e2e_names() == (crc, counter)
        assert plan.clamps(spec) == tuple((n, lo, hi, nf == "SNA") for n, lo, hi, nf in clamps)
        assert [s.name for s in plan.checked(spec)] == [lim.name for lim in pipe.codec._checked[name]]


def test_a_message_without_cycle_time_is_refused_as_the_pipeline_does(tmp_path):
    dbc = tmp_path / "tiltcan.dbc"
    from tiltcan.resources import dbc_path

    dbc.write_text(dbc_path().read_text().replace('BA_ "GenMsgCycleTime" BO_ 512 10;\n', ""))
    with pytest.raises(DatabaseError, match="TiltEstimate has no GenMsgCycleTime"):
        BatchPlan(load_settings(), load_table(dbc))
