"""GridResponder fusion layer: feature tables, paper mode (PCA → t-SNE), detectors, metrics.

Works on arrays and DataFrames only (no grid, cyber, cases or env imports). Entry points:
:func:`~gridresponder.fusion.report.analyze` (→ :class:`~gridresponder.fusion.report.
FusionReport`), :class:`~gridresponder.fusion.online.OnlineDetector`,
:func:`~gridresponder.fusion.plot.plot_paper_figure` and
:func:`~gridresponder.fusion.plot.plot_cause_figure`, the table schema (v1 and v2) in
:mod:`gridresponder.fusion.features`, the label rules (``LabelRule``, ``cause_labels``,
``CAUSES``) in :mod:`gridresponder.fusion.labels` (re-exported by ``features``), and the
leak check :func:`~gridresponder.fusion.leakage.label_copies` for dataset tests.
"""
