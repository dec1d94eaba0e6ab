"""dcs-gcs: ground-control mission planner for dynamic compressed sensing of unsteady flows.

The science (``flow``, ``pod``, ``sensing``, ``trajectory``, ``reconstruct``, ``planner``)
imports no MAVLink and no UI code; the ground station (``mission``, ``link``, ``cli``,
``tui``) and the SITL vehicle depend on it, never the reverse.
"""

__version__ = "0.1.0"
