"""Batch twins of the streaming estimators: the whole bank over whole arrays.

    from tiltcan.estimation.batch import BatchInputs, BatchBank, run_batch, with_params

    inputs = BatchInputs.from_arrays(pendulum=(t_p, phi), gyro=(t_g, rate), accel=(t_a, ax, ay))
    bank = BatchBank(inputs)                      # caches acceptance and differentiators
    res = bank.run(with_params(settings, damping=0.03, inertia=0.007))
    res["kalman"]                                 # after every event, feed order
    res.at_ticks(ticks)["alg3"]                   # as the log loop's ticks read it

Agrees with ``EstimatorBank`` fed the same events to 1e-9 deg (tests/estimation/test_batch.py).
See docs/estimators.md, "Batch twins".
"""

from tiltcan.estimation.batch.inputs import ACCEL, GYRO, OTHER, PENDULUM, BatchInputs
from tiltcan.estimation.batch.result import ANGLES, VALUES, BatchResult
from tiltcan.estimation.batch.params import PARAMS, with_params
from tiltcan.estimation.batch.run import BatchBank, run_batch

__all__ = ["ACCEL", "ANGLES", "GYRO", "OTHER", "PARAMS", "PENDULUM", "VALUES", "BatchBank", "BatchInputs",
           "BatchResult", "run_batch", "with_params"]
