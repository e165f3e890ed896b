"""Drive simulator with ground truth: writes drive folders rtkdr can read.

API::

    from rtkdr.sim import simulate, write_drive, list_scenarios
    sim = simulate("urban-canyon", seed=3, overrides={"gnss.rate_hz": 10})
    write_drive(sim, "drives/urban3")

Pipeline: :mod:`~rtkdr.sim.scenarios` (preset routes) -> :mod:`~rtkdr.sim.road`
(geometry) -> :mod:`~rtkdr.sim.profile` (jerk-limited speed) ->
:mod:`~rtkdr.sim.trajectory` (exact truth at any time) ->
:mod:`~rtkdr.sim.sensors` and :mod:`~rtkdr.sim.gnss` (measurements) ->
:mod:`~rtkdr.sim.writer` (files). :mod:`~rtkdr.sim.integrate` is an
independent dead-reckoning integrator used to check the sensors.
See docs/simulator.md.
"""

from rtkdr.sim.drive import SimDrive, list_scenarios, simulate
from rtkdr.sim.params import NOISELESS, ParamError, SimParams, parse_value
from rtkdr.sim.writer import write_drive

__all__ = ["NOISELESS", "ParamError", "SimDrive", "SimParams", "list_scenarios", "parse_value", "simulate", "write_drive"]
