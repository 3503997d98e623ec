"""GridResponder fusion layer: feature tables, paper mode (PCA → t-SNE), detectors, metrics.

Works on arrays and DataFrames only (no grid, cyber, cases or env imports). Entry points:
:func:`~gridresponder.fusion.report.analyze` (→ :class:`~gridresponder.fusion.report.
FusionReport`), :class:`~gridresponder.fusion.online.OnlineDetector`,
:func:`~gridresponder.fusion.plot.plot_paper_figure`, and the table schema in
:mod:`gridresponder.fusion.features`.
"""
