"""Live autopilot links: the MAVLink companion loop and a simulated MAVLink vehicle.

Modules import pymavlink (the ``logs`` extra); import them directly:
:mod:`~thermaltrack.link.messages` (telemetry messages -> samples),
:mod:`~thermaltrack.link.commander` (orbit / mode commands with acks and safety checks),
:mod:`~thermaltrack.link.mavlink_companion` (the live loop),
:mod:`~thermaltrack.link.sim_vehicle` (the simulated vehicle).
"""
