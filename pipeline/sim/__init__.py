"""The built-in simulated MWD tool: seeded scenarios with known truth.

``simulate_run(Scenario(...))`` gives a downhole run (raw samples plus truth), ``plan_run`` the
same run planned, its samples made a chunk of tool time at a time (``RunPlan.chunks``, what the
live source plays);
``simulate_stand(...)`` gives calibration-stand rows. Its volts come from its own physics,
``forward_model`` (scipy's Rotation and the paper's eqs 1-8 written out), and what the tool
computes itself (toolface for its mud-pulse frames) from ``firmware``: the simulator is the
oracle the estimators are tested against and calls none of their functions that compute a
reading. The drillstring's interference per BHA (hard and soft iron, a BHA change) is
``interference``. Writers in :mod:`pipeline.sim.outputs` turn a run into files (CAN logs, MCAP,
mud-pulse pressure, and the rig's WITS depth feed, which ``rig`` also serves over TCP), ``live``
plays a run out in time as a source, ``args`` holds its command-line flags
(``add_scenario_args``, ``scenario_from_args``). Imports estimators (its value types),
transports (to write what the tool's bus and its rig's WITS link carry) and
:mod:`pipeline.files`.
"""

from pipeline.sim.args import add_scenario_args, floats, scenario_from_args
from pipeline.sim.can_outputs import send_run
from pipeline.sim.interference import TYPICAL_STEEL_BHA, BhaSpec
from pipeline.sim.live import SimulatedSource
from pipeline.sim.mudpulse import simulate_mudpulse
from pipeline.sim.outputs import DEFAULT_OUTPUTS, WRITERS, write_outputs
from pipeline.sim.rig import RigServer, bit_depth_m, depth_records
from pipeline.sim.run import (
    RunPlan,
    RunTruth,
    SimulatedRun,
    plan_run,
    scenario_reference,
    simulate_run,
)
from pipeline.sim.scenario import FAULT_KINDS, FaultSpec, ImpactSpec, InterferenceSpec, Scenario
from pipeline.sim.stand import (
    StandPositions,
    StandRows,
    random_attitudes,
    simulate_stand,
    stand_grid,
)
from pipeline.sim.tool import SimulatedTool, draw_tool

__all__ = [
    "DEFAULT_OUTPUTS",
    "FAULT_KINDS",
    "TYPICAL_STEEL_BHA",
    "WRITERS",
    "BhaSpec",
    "FaultSpec",
    "ImpactSpec",
    "InterferenceSpec",
    "RigServer",
    "RunPlan",
    "RunTruth",
    "Scenario",
    "SimulatedRun",
    "SimulatedSource",
    "SimulatedTool",
    "StandPositions",
    "StandRows",
    "add_scenario_args",
    "bit_depth_m",
    "depth_records",
    "draw_tool",
    "floats",
    "plan_run",
    "random_attitudes",
    "scenario_from_args",
    "scenario_reference",
    "send_run",
    "simulate_mudpulse",
    "simulate_run",
    "simulate_stand",
    "stand_grid",
    "write_outputs",
]
