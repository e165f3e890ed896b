"""Drive simulator with ground truth: writes drive folders rtkdr can read.

API::

    from rtkdr.sim import simulate, write_drive, list_scenarios
    sim = simulate("urban-canyon", seed=3, overrides={"gnss.rate_hz": 10})
    sim = simulate("deep-urban", seed=0, gnss_profile="dgps-1hz", vehicle_profile="can-5hz-noimu")
    write_drive(sim, "drives/urban3")

Receivers and cars are named profiles (:mod:`~rtkdr.sim.profiles`:
``GNSS_PROFILES``, ``VEHICLE_PROFILES``); the defaults are the original model.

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
from rtkdr.sim.profiles import GNSS_PROFILES, VEHICLE_PROFILES
from rtkdr.sim.writer import write_drive

__all__ = ["GNSS_PROFILES", "NOISELESS", "VEHICLE_PROFILES", "ParamError", "SimDrive", "SimParams", "list_scenarios",
           "parse_value", "simulate", "write_drive"]
