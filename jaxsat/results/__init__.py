"""What a user gets on disk: atomic files, the output folder (reuse, writing), summary.csv and the
tables printed, the progress line."""

from .files import check_output_folder, csv_text, remove_stale_temporaries, write_atomic, write_json
from .folder import RunStatus, load_all, reusable, write_results
from .progress import Progress
from .summary import SUMMARY_COLUMNS, folder_summary_rows, rebuild_summary, summarize_folders, table

__all__ = [
    "SUMMARY_COLUMNS",
    "Progress",
    "RunStatus",
    "check_output_folder",
    "csv_text",
    "folder_summary_rows",
    "load_all",
    "rebuild_summary",
    "remove_stale_temporaries",
    "reusable",
    "summarize_folders",
    "table",
    "write_atomic",
    "write_json",
    "write_results",
]
