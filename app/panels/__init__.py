"""GUI panels of the inspector: each a small class owning one viser folder (or a tab's content)."""

from .charts import ChartsPanel
from .evaluate import EvaluatePanel
from .export import ExportPanel
from .info import InfoPanel
from .overlay import OverlayPanel
from .plots import PlotsPanel
from .selection import SelectionPanel
from .trial import TrialPanel
from .view import ViewPanel, compact_legend_html
from .whatif import WhatIfPanel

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
