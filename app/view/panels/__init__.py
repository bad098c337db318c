"""GUI panels of the inspector: each a small class owning one viser folder (or a tab's content)."""

from app.view.panels.charts import ChartsPanel
from app.view.panels.evaluate import EvaluatePanel
from app.view.panels.export import ExportPanel
from app.view.panels.info import InfoPanel
from app.view.panels.overlay import OverlayPanel
from app.view.panels.plots import PlotsPanel
from app.view.panels.selection import SelectionPanel
from app.view.panels.trial import TrialPanel
from app.view.panels.view import ViewPanel, compact_legend_html
from app.view.panels.whatif import WhatIfPanel

__all__ = [
    "ChartsPanel",
    "EvaluatePanel",
    "ExportPanel",
    "InfoPanel",
    "OverlayPanel",
    "PlotsPanel",
    "SelectionPanel",
    "TrialPanel",
    "ViewPanel",
    "WhatIfPanel",
    "compact_legend_html",
]
