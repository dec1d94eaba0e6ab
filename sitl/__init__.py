"""Built-in SITL: a PX4- or ArduPilot-style MAVLink 2 vehicle moving in a flow field.

Command ``dcs-sitl`` (:mod:`sitl.__main__`); in-process :class:`sitl.vehicle.Vehicle`;
child-process launcher :class:`sitl.launcher.SitlProcess`. Imports only ``dcs_gcs.flow`` and
``dcs_gcs.geo`` from the rest of the project.
"""
