"""Scoring tiltcan's outputs against a reference, and the figures of it.

* :mod:`~tiltcan.evaluation.scoring`: output frames decoded and E2E-checked into series,
  the references (simulation truth, PotAngle), the error statistics per signal;
* :mod:`~tiltcan.evaluation.sources`: what ``tiltcan evaluate`` scores (an output log, or an
  input log run through the pipeline first) and against what;
* :mod:`~tiltcan.evaluation.plots`: the figures (matplotlib, the ``plot`` extra).

Reading a long output log back as arrays is a log reader's job: :mod:`tiltcan.offline.readback`.
"""

from tiltcan.evaluation.scoring import ANGLE_SIGNALS, Score, Series, decode_outputs, load_truth, pot_reference, score

__all__ = ["ANGLE_SIGNALS", "Score", "Series", "decode_outputs", "load_truth", "pot_reference", "score"]
