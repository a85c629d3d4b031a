"""The figures and the report of a run: the scan panel, the map figures, the bag's own views.

The face of the room: :func:`write_run_outputs` (``run_report``) writes a run's figures, tables
and maps into its output folder; :func:`plot_scan_panel` and :func:`summary_table` (``scan_panel``) are
the paper's Fig. 6 and its tables; ``map_layers`` holds the pure layer arithmetic that the map figures
(``map_figures``) draw; :func:`render_bag_views` (``bag_views``) draws what a bag holds as a viewer would
show it. Figures are drawn on bare Agg figures (``figures``), never pyplot.
"""

from typing import TYPE_CHECKING

from terrain_mapping.domain.lazy_face import lazy_face

if TYPE_CHECKING:
    from terrain_mapping.report.bag_views import render_bag_views as render_bag_views
    from terrain_mapping.report.run_report import write_run_outputs as write_run_outputs
    from terrain_mapping.report.scan_panel import plot_scan_panel as plot_scan_panel
    from terrain_mapping.report.scan_panel import summary_table as summary_table

__all__, __getattr__ = lazy_face(__name__, __file__)
