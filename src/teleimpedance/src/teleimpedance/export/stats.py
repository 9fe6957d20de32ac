"""Per-key normalisation statistics (mean, std, min, max) of a demonstration and of a dataset.

Statistics are per dimension of a key's last axis (an (N, 7) key has 7 means); images are
per colour channel, in pixel units (0..255), estimated from up to :data:`IMAGE_FRAMES` evenly
spaced frames of each demonstration (all pixels of those frames). Boolean keys count as 0/1.
Non-finite values are left out of the sums (``count`` says how many values entered); a dimension
with no finite value has None (JSON null) for its mean, std, min and max.
A dataset's statistics combine its demonstrations' exactly (count-weighted moments), so they
equal the statistics of all samples concatenated, up to rounding.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from typing import Any

import numpy as np

IMAGE_FRAMES = 100


def _listed(values: np.ndarray) -> list[float | None]:
    """JSON-ready: non-finite values (no finite sample in a dimension) become None."""
    return [float(v) if np.isfinite(v) else None for v in np.asarray(values, dtype=np.float64)]
SKIPPED = ("time", "success")


def key_statistics(value: np.ndarray, image: bool = False) -> dict[str, list[float]] | None:
    """``{"count", "mean", "std", "min", "max"}`` per dimension of one (N, ...) array.

    Returns None for arrays with no samples, no numeric dtype or a 0-d shape.
    """
    arr = np.asarray(value)
    if arr.ndim == 0 or len(arr) == 0 or arr.dtype.kind not in "biuf":
        return None
    if image:
        step = max(1, len(arr) // IMAGE_FRAMES)
        flat = arr[::step].reshape(-1, arr.shape[-1])
    else:
        flat = arr.reshape(len(arr), -1)
    x = flat.astype(np.float64)
    ok = np.isfinite(x)
    count = ok.sum(axis=0)
    xz = np.where(ok, x, 0.0)
    with np.errstate(invalid="ignore", divide="ignore"):
        mean = xz.sum(axis=0) / count
        var = np.where(ok, (x - mean) ** 2, 0.0).sum(axis=0) / count
    lo = np.where(ok, x, np.inf).min(axis=0)
    hi = np.where(ok, x, -np.inf).max(axis=0)
    return {
        "count": _listed(count),
        "mean": _listed(mean),
        "std": _listed(np.sqrt(var)),
        "min": _listed(lo),
        "max": _listed(hi),
    }


def demo_statistics(arrays: Mapping[str, np.ndarray]) -> dict[str, dict[str, list[float]]]:
    """Statistics of every numeric key of one demonstration (``obs/images/*`` per channel)."""
    out = {}
    for key, value in arrays.items():
        if key in SKIPPED:
            continue
        st = key_statistics(value, image=key.startswith("obs/images/"))
        if st is not None:
            out[key] = st
    return out


def combine(per_demo: Iterable[Mapping[str, Mapping[str, list[float]]]]) -> dict[str, Any]:
    """Dataset statistics from the demonstrations' (keys present in any demo)."""
    acc: dict[str, list[np.ndarray]] = {}
    for stats in per_demo:
        for key, st in stats.items():
            n = np.asarray(st["count"], dtype=np.float64)
            m = np.nan_to_num(np.asarray(st["mean"], dtype=np.float64))
            s = np.nan_to_num(np.asarray(st["std"], dtype=np.float64))
            lo = np.asarray(st["min"], dtype=np.float64)
            hi = np.asarray(st["max"], dtype=np.float64)
            lo, hi = np.where(np.isnan(lo), np.inf, lo), np.where(np.isnan(hi), -np.inf, hi)
            if key not in acc:
                acc[key] = [n, n * m, n * (s**2 + m**2), lo, hi]
                continue
            a = acc[key]
            if a[0].shape != n.shape:
                continue  # a key whose shape differs between demos: the first shape wins
            a[0] = a[0] + n
            a[1] = a[1] + n * m
            a[2] = a[2] + n * (s**2 + m**2)
            a[3] = np.minimum(a[3], lo)
            a[4] = np.maximum(a[4], hi)
    out: dict[str, Any] = {}
    for key, (n, s1, s2, lo, hi) in acc.items():
        with np.errstate(invalid="ignore", divide="ignore"):
            mean = s1 / n
            std = np.sqrt(np.maximum(s2 / n - mean**2, 0.0))
        out[key] = {
            "count": _listed(n),
            "mean": _listed(mean),
            "std": _listed(std),
            "min": _listed(lo),
            "max": _listed(hi),
        }
    return out
