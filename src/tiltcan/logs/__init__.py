"""The log loop: CAN log files in and out, through python-can.

Names are imported on first use: the batch engine needs :class:`ProcessReport` and the
format table without python-can or the streaming pipeline.
"""

from typing import Any

__all__ = ["FrameWriter", "ProcessReport", "process_log", "read_frames", "run_frames"]

_WHERE = {"FrameWriter": "formats", "read_frames": "formats", "ProcessReport": "report",
          "process_log": "process", "run_frames": "process"}


def __getattr__(name: str) -> Any:
    module = _WHERE.get(name)
    if module is None:
        raise AttributeError(f"module 'tiltcan.logs' has no attribute {name!r}")
    import importlib

    return getattr(importlib.import_module(f"tiltcan.logs.{module}"), name)
