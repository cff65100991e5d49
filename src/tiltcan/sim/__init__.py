"""The physics simulator: rig, motions, vibration, sensors, scenarios (arrays, no pipeline).

Public API::

    from tiltcan.sim import simulate, SimResult, Rig, SCENARIOS
    result = simulate("sigmoid-ride", seconds=8, seed=1)

Frames and log files: :mod:`tiltcan.sim.logwriter`.
"""

from tiltcan.sim.rig import Rig, load_rig
from tiltcan.sim.scenarios import SCENARIOS, Scenario, get_scenario
from tiltcan.sim.sensors import FrameFaults, SensorSuite
from tiltcan.sim.simulator import SimResult, simulate
from tiltcan.sim.vibration import VIBRATION_LEVELS, parse_vibration

__all__ = [
    "SCENARIOS",
    "VIBRATION_LEVELS",
    "FrameFaults",
    "Rig",
    "Scenario",
    "SensorSuite",
    "SimResult",
    "get_scenario",
    "load_rig",
    "parse_vibration",
    "simulate",
]
