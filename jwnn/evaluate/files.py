"""JSON-safe values for result records (shared by the runner, reports and sweeps)."""
from __future__ import annotations

import math

import numpy as np


def finite(x):
    """``float(x)``, or None when it is NaN or infinite (JSON has neither)."""
    x = float(x)
    return x if math.isfinite(x) else None


def jsonable(obj):
    """JSON-safe copy: NaN/inf -> None, numpy arrays and scalars -> Python lists and numbers."""
    if isinstance(obj, dict):
        return {str(k): jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [jsonable(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return jsonable(obj.tolist())
    if isinstance(obj, (np.floating, float)):
        return finite(obj)
    if isinstance(obj, np.integer):
        return int(obj)
    return obj
