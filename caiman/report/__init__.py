"""Reports: the paper's success-rate figures and statistics from MLflow runs or an exported CSV.

`build_report(experiment, profile, out, source)` writes one experiment's report folder;
`build_all(out_root)` does it for every paper experiment present in the store.
"""

from caiman.report.build import ReportResult, build_all, build_report
from caiman.report.data import collect, export_histories
from caiman.report.export import read_histories, write_histories
from caiman.report.figures import cai_contact_figure, success_figure

__all__ = [
    "ReportResult",
    "build_all",
    "build_report",
    "cai_contact_figure",
    "collect",
    "export_histories",
    "read_histories",
    "success_figure",
    "write_histories",
]
