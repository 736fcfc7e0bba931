"""The built-in simulated MWD tool: seeded scenarios with known truth.

``simulate_run(Scenario(...))`` gives a downhole run (raw samples plus truth);
``simulate_stand(...)`` gives calibration-stand rows. Writers in :mod:`pipeline.sim.outputs`
turn a run into files; transports register more writers there.
"""

from pipeline.sim.run import SimulatedRun, simulate_run
from pipeline.sim.scenario import FAULT_KINDS, FaultSpec, ImpactSpec, InterferenceSpec, Scenario
from pipeline.sim.stand import StandRows, random_attitudes, simulate_stand, stand_grid
from pipeline.sim.tool import SimulatedTool, draw_tool

__all__ = [
    "FAULT_KINDS",
    "FaultSpec",
    "ImpactSpec",
    "InterferenceSpec",
    "Scenario",
    "SimulatedRun",
    "SimulatedTool",
    "StandRows",
    "draw_tool",
    "random_attitudes",
    "simulate_run",
    "simulate_stand",
    "stand_grid",
]
