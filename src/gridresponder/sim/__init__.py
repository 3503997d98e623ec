"""Orchestration: the plant and the control centre wired together, runs scored from the truth.

The only layer that holds both sides of the plant | control-centre wall: it builds the plant,
hands the engine the master's side of the wire, runs the day, and scores it from the plant's
log (``gridresponder run``), or serves it live with the HMI (``gridresponder testbed``).
"""
