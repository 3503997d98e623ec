"""Generated cases: Volt-Var devices, SCADA layout and scenarios for any pandapower network.

:mod:`~gridresponder.casegen.placement` measures where devices help,
:mod:`~gridresponder.casegen.generate` runs the whole procedure with its feasibility check
(``gridresponder cases generate``), :mod:`~gridresponder.casegen.scenarios` writes the
generated case's N-1 and DoS scenario files.
"""
