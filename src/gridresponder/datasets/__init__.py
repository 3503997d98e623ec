"""Fusion datasets generated from the plant (labels from its truth, features from the wire).

:mod:`~gridresponder.datasets.draw` draws scenario-days from independent cyber, physical,
cyber-physical and benign processes; :mod:`~gridresponder.datasets.generate` runs them on the
plant with the control centre's poll, estimator and evidence row, and labels each hour.
"""

from gridresponder.datasets.draw import DrawConfig, ScenarioDrawer
from gridresponder.datasets.generate import DatasetConfig, generate_dataset, simulate_day

__all__ = ["DatasetConfig", "DrawConfig", "ScenarioDrawer", "generate_dataset", "simulate_day"]
