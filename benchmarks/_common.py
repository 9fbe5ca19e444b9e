"""Shared pieces of the benchmark scripts: header, data, evaluation, a 1-NN baseline.

Run the scripts from the repository root, e.g. ``python benchmarks/bench_accuracy.py``;
they import this module as ``_common`` (the script's folder is on ``sys.path``).
For timings, start Python without the two OpenBLAS variables some images set,
which slow a current numpy::

    env -u OPENBLAS_CORETYPE -u OPENBLAS_L2_SIZE python benchmarks/bench_resources.py
"""

import os
import platform
import sys
from pathlib import Path

import numpy as np

# one measurement, one table formatter and one cosine 1-NN baseline for the
# command line and the benchmarks
from skdroso._bench import NearestReferenceClassifier, fit_and_score, markdown_table
from skdroso.datasets import load_traversal_pair
from skdroso.preprocessing import ImagePreprocessor

__all__ = [
    "DATA",
    "DATASETS",
    "NearestReferenceClassifier",
    "SPREAD_COLUMNS",
    "evaluate",
    "header",
    "load_dataset",
    "markdown_table",
    "mean_std_rows",
]

#: ``../shared/data`` seen from the repository root (never copied into the repository).
DATA = Path(__file__).resolve().parents[1].parent / "shared" / "data"

#: The two real data sets of the benchmarks, as ``load_traversal_pair`` arguments.
DATASETS = {
    "nordland": dict(
        title="Nordland summer -> winter, places 1000-1999",
        reference="nordland/summer",
        query="nordland/winter",
        pairing="name",
        places=range(1000, 2000),
        tolerance=1,
    ),
    "corridor": dict(
        title="Corridor ref -> query, 111 places",
        reference="corridor/ref",
        query="corridor/query",
        pairing="index",
        places=None,
        tolerance=2,
    ),
}

#: ``markdown_table`` columns of the "mean ± std" texts of :func:`mean_std_rows`.
SPREAD_COLUMNS = [
    ("recall_at_1_text", "recall@1", ""),
    ("pr_auc_matches_text", "PR-AUC (matches)", ""),
    ("pr_auc_queries_text", "PR-AUC (queries)", ""),
]

_TIMING_VARIABLES = ("OPENBLAS_CORETYPE", "OPENBLAS_L2_SIZE")


def header():
    """Machine, versions and BLAS threads, as a few markdown lines."""
    import cv2
    import scipy
    import sklearn
    from threadpoolctl import threadpool_info

    import skdroso
    from skdroso._core.kernels import available

    pools = ", ".join(
        f"{p.get('internal_api')} {p.get('version')} ({p.get('num_threads')} threads"
        f", {p.get('threading_layer', 'n/a')})"
        for p in threadpool_info()
    )
    set_vars = [name for name in _TIMING_VARIABLES if name in os.environ]
    lines = [
        f"- machine: {platform.platform()}, {_cpu_name()}, "
        f"{os.cpu_count()} logical CPUs",
        f"- python {platform.python_version()}, numpy {np.__version__}, "
        f"scipy {scipy.__version__}, scikit-learn {sklearn.__version__}, "
        f"opencv {cv2.__version__}, skdroso {skdroso.__version__}",
        f"- thread pools: {pools or 'none loaded'}",
        "- compiled kernels (skdroso._core._ckernels): "
        + ("in use" if available() else "NOT built: numpy and scipy fallback"),
        "- timing environment: "
        + (
            f"{', '.join(set_vars)} set (unset them for timings)"
            if set_vars
            else "OPENBLAS_CORETYPE and OPENBLAS_L2_SIZE unset"
        ),
    ]
    return "\n".join(lines)


def _cpu_name():
    try:
        with open("/proc/cpuinfo") as info:
            for line in info:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def load_dataset(name, *, patch_normalization=8):
    """Read a data set and preprocess it with :class:`ImagePreprocessor`.

    Parameters
    ----------
    name : {"nordland", "corridor"}
    patch_normalization : int or None, default=8
        Passed to ``ImagePreprocessor`` (8 is its default; None is raw pixels).

    Returns
    -------
    X_ref, y_ref, X_q, y_q : ndarrays
        Preprocessed rows (2048 float32 pixels each) and place labels.
    tolerance : int
    """
    spec = DATASETS[name]
    reference, query = DATA / spec["reference"], DATA / spec["query"]
    if not (reference.is_dir() and query.is_dir()):
        sys.exit(
            f"benchmark data not found: expected '{reference}' and '{query}'.\n"
            "The benchmarks read ../shared/data next to the repository (see its README);"
            " it is not part of the repository and is not downloaded."
        )
    data = load_traversal_pair(
        reference, query, pairing=spec["pairing"], places=spec["places"],
        tolerance=spec["tolerance"],
    )
    pre = ImagePreprocessor(patch_normalization=patch_normalization)
    X_ref = pre.fit_transform(data.X_reference)
    X_q = pre.transform(data.X_query)
    return X_ref, data.y_reference, X_q, data.y_query, spec["tolerance"]


def evaluate(model, X_ref, y_ref, X_q, y_q, tolerance, *, fit=True):
    """Fit ``model`` on the reference rows and score it on the query rows.

    :func:`skdroso._bench.fit_and_score`, the measurement of ``skdroso
    evaluate``: the predicted place and its confidence come from one call
    (:func:`skdroso.metrics.predict_with_confidence`).

    Returns
    -------
    row : dict
        ``recall_at_1``, ``pr_auc_matches``, ``pr_auc_queries`` and ``fit_s``
        (None when ``fit=False``).
    y_pred, confidence : ndarrays
        For the PR curves.
    """
    figures = fit_and_score(
        model, X_ref, y_ref, X_q, y_q, tolerance=tolerance, recall=("matches", "queries"),
        ks=(), fit=fit,
    )
    keys = ("recall_at_1", "pr_auc_matches", "pr_auc_queries", "fit_s")
    return {key: figures[key] for key in keys}, figures["y_pred"], figures["confidence"]


def mean_std_rows(runs, keys):
    """Mean and standard deviation of ``keys`` over a list of row dicts.

    Returns a dict with ``<key>`` (mean), ``<key>_std`` (population std, 0
    for one run), ``<key>_text`` ("0.210 ± 0.004" or "0.211" for one run)
    and ``n_runs``.
    """
    out = {"n_runs": len(runs)}
    for key in keys:
        values = np.array([run[key] for run in runs], dtype=float)
        mean, std = float(values.mean()), float(values.std())
        out[key], out[f"{key}_std"] = mean, std
        out[f"{key}_text"] = f"{mean:.3f}" if len(runs) == 1 else f"{mean:.3f} ± {std:.3f}"
    return out
