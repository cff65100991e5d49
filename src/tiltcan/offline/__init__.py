"""The offline (batch) engine of ``tiltcan process``: whole logs as arrays.

    read_arrays (numpy on the raw text/bytes) -> vector E2E + decode (DBC layouts from
    cantools) -> input store over arrays -> estimators sampled at the tick times
    -> vector status/diagnostics -> bulk encode + E2E -> output log

Same semantics as :class:`tiltcan.pipeline.Pipeline` fed frame by frame: the output
log is byte-identical (tests/logs/test_batch_equivalence.py). Import
``tiltcan.offline.engine`` for :func:`process_log_batch`.
"""
