"""The evaluation harness: any tracker on any clips with one set of metrics.

- :mod:`~jwnn.evaluate.adapters`: ``init`` / ``update`` objects for DRASiW and OpenCV trackers.
- :mod:`~jwnn.evaluate.registry`: tracker names -> factories and availability.
- :mod:`~jwnn.evaluate.runner`: one clip at a time, result files, resume, failures.
- :mod:`~jwnn.evaluate.batch`: DRASiW vmapped over clips, sharded over devices (and hosts).
- :mod:`~jwnn.evaluate.report`: report.json / report.md and the plots.
- :mod:`~jwnn.evaluate.sweep`: parameter grids in one batched run.
"""
from jwnn.evaluate import adapters, batch, registry, report, runner, sweep
from jwnn.evaluate.adapters import DrasiwAdapter, OpenCVAdapter, ReplayTracker
from jwnn.evaluate.batch import evaluate_batch, run_batch
from jwnn.evaluate.report import write_report
from jwnn.evaluate.runner import clip_metrics, run, track_clip
from jwnn.evaluate.sweep import run_sweep

__all__ = ["adapters", "batch", "registry", "report", "runner", "sweep", "DrasiwAdapter",
           "OpenCVAdapter", "ReplayTracker", "evaluate_batch", "run_batch", "write_report",
           "clip_metrics", "run", "track_clip", "run_sweep"]
