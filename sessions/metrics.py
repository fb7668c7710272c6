"""The figures of merit shared by the procedures (judging a run as it happens) and the analysis (judging it
afterwards). The attitude error and "converged" they both use are the toolkit's (bridge/attitude.py), so a verdict
and its report can never disagree about what they mean."""

from __future__ import annotations

import numpy as np


def rms(x: np.ndarray) -> float | None:
    x = np.asarray(x, float)
    return float(np.sqrt(np.mean(x * x))) if x.size else None
