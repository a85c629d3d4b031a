"""The figures and the report of a run: the scan panel, the map figures, the bag's own views.

The face of the room: :func:`write_run_outputs` (``run_report``) writes a run's figures, tables
and maps into its output folder; :func:`plot_scan_panel` and :func:`summary_table` (``scan_panel``) are
the paper's Fig. 6 and its tables; ``map_layers`` holds the pure layer arithmetic that the map figures
(``map_figures``) draw; :func:`render_bag_views` (``bag_views``) draws what a bag holds as a viewer would
show it. Figures are drawn on bare Agg figures (``figures``), never pyplot.
"""

from terrain_mapping.report.bag_views import render_bag_views
from terrain_mapping.report.run_report import write_run_outputs
from terrain_mapping.report.scan_panel import plot_scan_panel, summary_table

__all__ = ["plot_scan_panel", "render_bag_views", "summary_table", "write_run_outputs"]
