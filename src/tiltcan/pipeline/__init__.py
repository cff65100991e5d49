"""The pipeline: joins the CAN layer and the estimators. No sockets, files or clocks.

``Pipeline`` is imported lazily so that ``tiltcan.pipeline.settings`` (which the
configuration model needs) can be imported without the estimators.
"""

from typing import Any

__all__ = ["Pipeline"]


def __getattr__(name: str) -> Any:
    if name == "Pipeline":
        from tiltcan.pipeline.pipeline import Pipeline

        return Pipeline
    raise AttributeError(f"module 'tiltcan.pipeline' has no attribute {name!r}")
