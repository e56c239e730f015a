"""Export recorded runs and campaigns as per-sample Parquet or CSV tables (no ROS).

``export_run`` / ``export_campaign`` (core), each topic's rows (rows), the table columns and
writers (tables), and the command line ``ros2 run superb_experiments export`` (cli).
docs/export.md.
"""

from superb_experiments.export.core import (
    ExportOptions,
    ExportResult,
    export_campaign,
    export_run,
    runs_table,
)
from superb_experiments.export.tables import FORMATS, Column, TableWriter

__all__ = ["FORMATS", "Column", "ExportOptions", "ExportResult", "TableWriter",
           "export_campaign", "export_run", "runs_table"]
