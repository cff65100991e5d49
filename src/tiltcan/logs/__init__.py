"""The log loop: CAN log files in and out, through python-can."""

from tiltcan.logs.formats import FrameWriter, read_frames
from tiltcan.logs.process import ProcessReport, process_log, run_frames

__all__ = ["FrameWriter", "ProcessReport", "process_log", "read_frames", "run_frames"]
