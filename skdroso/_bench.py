"""Measurements behind the command line's tables: accuracy, speed and size of models.

The functions return rows (dicts) and leave the printing to the caller, so that
``python -m skdroso`` and the scripts in ``benchmarks/`` report the same
numbers from one copy of the measuring code; :func:`markdown_table` formats
the rows for both.
"""

import io
import os
import pickle
import tempfile
import time
import warnings

import numpy as np
from sklearn.base import BaseEstimator, ClassifierMixin, clone
from sklearn.ensemble import BaggingClassifier
from sklearn.exceptions import ConvergenceWarning
from sklearn.frozen import FrozenEstimator
from sklearn.linear_model import LogisticRegression
from sklearn.neighbors import KNeighborsClassifier
from sklearn.pipeline import make_pipeline
from sklearn.random_projection import SparseRandomProjection
from sklearn.utils.validation import check_is_fitted, validate_data

from . import io as model_io
from ._classifier import DrosoNetClassifier, FlyNetClassifier
from ._ensemble import VotingDrosoEnsemble
from .metrics import (
    predict_with_confidence,
    recall_at_1,
    recall_at_100_precision,
    recall_at_k,
    sequential_pr_auc,
)
from .preprocessing import ImagePreprocessor
from .sequence import SequenceMatcher

#: Table "Inference times and memory usage comparison" of Arcanjo et al. (2022):
#: prediction time per frame (ms), frames per second and memory size (MB) on a
#: Ryzen 7 4000 CPU, 1000 places of 2048 pixels, 64 voting members.
# iterations of each bagging member's logistic regression (see bagging_peer)
_PEER_LR_ITER = 10

PAPER_RESOURCES = {
    "FlyNet": {"paper_ms": 1.0, "paper_fps": 1000, "paper_mb": 0.26},
    "DrosoNet": {"paper_ms": 1.0, "paper_fps": 1000, "paper_mb": 0.19},
    "Voting": {"paper_ms": 30.0, "paper_fps": 33, "paper_mb": 12.16},
}


def fly_models(
    *, n_estimators=64, random_state=None, n_jobs=None, images=True, vote_range=0.5,
    preprocessor=None, sequence_length=None,
):
    """The three models the tables compare: FlyNet, DrosoNet and the voting ensemble.

    Parameters
    ----------
    n_estimators : int, default=64
        Members of the voting ensemble.

    random_state : int or None, default=None
        Seed of every model.

    n_jobs : int or None, default=None
        Parallel jobs of the ensemble's fit.

    images : bool, default=True
        Put each model behind an :class:`~skdroso.preprocessing.ImagePreprocessor`
        so it takes images or image paths; False gives the bare models, which
        take flat rows of pixels.

    vote_range : int, float or None, default=0.5
        Vote range of the ensemble.

    preprocessor : ImagePreprocessor, default=None
        The preprocessing (cloned for each model) where ``images`` is True;
        ``ImagePreprocessor()`` when None.

    sequence_length : int or None, default=None
        Add a ``"Voting (n) + sequence"`` model: the same ensemble under a
        :class:`~skdroso.sequence.SequenceMatcher` of this length, through a
        :class:`~sklearn.frozen.FrozenEstimator`, so that it reuses the
        ensemble's fit (fit the models in the order of the dict).

    Returns
    -------
    models : dict of str to estimator
        Unfitted models, keyed by a display name (``"Voting"`` carries the
        number of members in parentheses).

    Examples
    --------
    >>> from skdroso._bench import fly_models
    >>> list(fly_models(n_estimators=4))
    ['FlyNet', 'DrosoNet', 'Voting (4)']
    >>> list(fly_models(n_estimators=4, sequence_length=10))[-1]
    'Voting (4) + sequence'
    """
    models = {
        "FlyNet": FlyNetClassifier(random_state=random_state),
        "DrosoNet": DrosoNetClassifier(random_state=random_state),
        f"Voting ({n_estimators})": VotingDrosoEnsemble(
            n_estimators=n_estimators, vote_range=vote_range, random_state=random_state,
            n_jobs=n_jobs,
        ),
    }
    if images:
        preprocessor = ImagePreprocessor() if preprocessor is None else preprocessor
        models = {
            name: make_pipeline(clone(preprocessor), m) for name, m in models.items()
        }
    if sequence_length is not None:
        ensemble = models[f"Voting ({n_estimators})"]
        models[f"Voting ({n_estimators}) + sequence"] = SequenceMatcher(
            FrozenEstimator(ensemble), sequence_length=sequence_length
        )
    return models


def model_size(model):
    """Bytes of the model file of ``model``, and which format measured it.

    Parameters
    ----------
    model : fitted estimator

    Returns
    -------
    n_bytes : int
        Size of the file :func:`skdroso.io.save` writes, or of
        ``pickle.dumps(model)`` for a model that format does not store (a
        scikit-learn estimator compared with the fly models).

    file_format : {"skdroso.io", "pickle"}
        Which of the two was measured.
    """
    with tempfile.TemporaryDirectory() as folder:
        path = os.path.join(folder, "model")
        try:
            model_io.save(model, path)
        except TypeError:  # a class the skdroso format does not store
            buffer = io.BytesIO()
            pickle.dump(model, buffer, protocol=pickle.HIGHEST_PROTOCOL)
            return buffer.tell(), "pickle"
        return os.path.getsize(path), "skdroso.io"


class NearestReferenceClassifier(ClassifierMixin, BaseEstimator):
    """1-nearest-neighbour place recognition with cosine similarity as its score.

    The references are normalised once; a query's scores are one matrix
    product with them. ``decision_function`` is the negative cosine distance
    ``cos - 1`` of a query to the closest reference image of each place, so
    the confidence of a match (the row maximum) is a real score, unlike the
    all-ones ``predict_proba`` of ``KNeighborsClassifier(n_neighbors=1)``.
    ``predict`` is the place of the nearest reference (the same as
    ``KNeighborsClassifier(n_neighbors=1, metric="cosine")`` up to ties).

    Examples
    --------
    >>> import numpy as np
    >>> from skdroso._bench import NearestReferenceClassifier
    >>> X = np.array([[1.0, 0.0], [0.0, 1.0], [1.0, 1.0]])
    >>> model = NearestReferenceClassifier().fit(X, ["a", "b", "a"])
    >>> model.predict([[0.9, 0.1], [0.1, 0.9]]).tolist()
    ['a', 'b']
    """

    def fit(self, X, y):
        """Normalise and keep the reference rows ``X`` of places ``y``."""
        X, y = validate_data(self, X, y, dtype=np.float32)
        self.classes_, y_index = np.unique(y, return_inverse=True)
        # references sorted by place: one maximum over each place's columns
        order = np.argsort(y_index, kind="stable")
        self._references = _unit_rows(X[order])
        self._starts = np.searchsorted(y_index[order], np.arange(len(self.classes_)))
        return self

    def decision_function(self, X):
        """``cos - 1`` of each query to the closest reference of each place."""
        check_is_fitted(self)
        X = validate_data(self, X, dtype=np.float32, reset=False)
        similarity = _unit_rows(X) @ self._references.T  # (n_queries, n_references)
        if len(self._starts) < similarity.shape[1]:
            similarity = np.maximum.reduceat(similarity, self._starts, axis=1)
        similarity -= 1
        return similarity

    def predict(self, X):
        """The place of the nearest reference of each query."""
        return self.classes_[np.argmax(self.decision_function(X), axis=1)]


def _unit_rows(X):
    norms = np.linalg.norm(X, axis=1, keepdims=True)
    return X / np.where(norms > 0, norms, 1)


def bagging_peer(*, n_estimators=64, n_components=192, random_state=None, n_jobs=None):
    """Bagged random projections + logistic regression, the nearest stock analogue.

    Every member sees every place (``bootstrap=False``: with one image per
    place a bootstrap would drop a third of the places from each member) and
    differs by its projection. ``max_iter=10`` stops lbfgs early on purpose,
    as a regulariser: with one image per place, one member on Nordland scored
    recall@1 / PR-AUC 0.120 / 0.265 after 10 iterations, 0.118 / 0.183 after
    20 and 0.027 / 0.022 after 100 (``C=1``); ``C=0.01`` run to convergence
    gave 0.124 / 0.291 at five times the cost. These were measured on the
    Nordland queries, so the choice favours the baseline.

    Parameters
    ----------
    n_estimators : int, default=64
        Members.

    n_components : int, default=192
        Dimensions of each member's random projection (DrosoNet's neurons).

    random_state : int or None, default=None
        Seed of the members' projections.

    n_jobs : int or None, default=None
        Parallel jobs of the fit and of the predictions.

    Returns
    -------
    bagging : sklearn.ensemble.BaggingClassifier

    Examples
    --------
    >>> from skdroso._bench import bagging_peer
    >>> bagging_peer(n_estimators=4).bootstrap
    False
    """
    member = make_pipeline(
        SparseRandomProjection(n_components), LogisticRegression(max_iter=_PEER_LR_ITER)
    )
    return BaggingClassifier(
        member, n_estimators=n_estimators, bootstrap=False, random_state=random_state,
        n_jobs=n_jobs,
    )


def peer_models(*, n_estimators=64, n_components=192, random_state=None, n_jobs=None):
    """What a user might pick instead of the fly models, for the resources table.

    Parameters
    ----------
    n_estimators, n_components, random_state, n_jobs
        Of the bagging peer, see :func:`bagging_peer`.

    Returns
    -------
    models : dict of str to estimator
        ``"1-NN cosine (numpy)"`` (:class:`NearestReferenceClassifier`),
        ``"sklearn 1-NN (brute)"`` (``KNeighborsClassifier(1, algorithm="brute")``)
        and ``"sklearn bagging (n)"`` (:func:`bagging_peer`).

    Examples
    --------
    >>> from skdroso._bench import peer_models
    >>> list(peer_models(n_estimators=4))
    ['1-NN cosine (numpy)', 'sklearn 1-NN (brute)', 'sklearn bagging (4)']
    """
    return {
        "1-NN cosine (numpy)": NearestReferenceClassifier(),
        "sklearn 1-NN (brute)": KNeighborsClassifier(n_neighbors=1, algorithm="brute"),
        f"sklearn bagging ({n_estimators})": bagging_peer(
            n_estimators=n_estimators, n_components=n_components,
            random_state=random_state, n_jobs=n_jobs,
        ),
    }


def _timed(function, *args):
    start = time.perf_counter()
    result = function(*args)
    return result, time.perf_counter() - start


def ms_per_frame(model, X, *, n_frames=15):
    """Median time of ``model.predict`` on one frame at a time, in milliseconds.

    A model with a live form (a :class:`~skdroso.sequence.SequenceMatcher`)
    is timed through ``model.stream().update(frame)``: it needs the frames
    before, which a lone frame given to ``predict`` does not have.

    Parameters
    ----------
    model : fitted estimator

    X : sequence of images or array-like
        Frames to predict; the first ``n_frames`` are timed, each once, after
        one untimed call that builds any lazy cache.

    n_frames : int, default=15
        Number of frames timed.

    Returns
    -------
    ms : float
    """
    if hasattr(model, "stream"):
        stream = model.stream()
        stream.update(X[0])
        times = [_timed(stream.update, X[i])[1] for i in range(min(n_frames, len(X)))]
        return 1e3 * float(np.median(times))
    model.predict(X[:1])
    times = [_timed(model.predict, X[i:i + 1])[1] for i in range(min(n_frames, len(X)))]
    return 1e3 * float(np.median(times))


def _progress_or_silent(progress):
    return progress if progress is not None else (lambda message: None)


def _fit(name, model, X, y, say):
    say(f"fitting {name} on {len(X)} places ...")
    _, seconds = _timed(model.fit, X, y)
    say(f"fitted {name} in {seconds:.2f} s")
    return seconds


def evaluate_models(models, data, *, tolerance, recall="matches", fit=True, progress=None):
    """Fit (optionally) and score models on a reference and a query traversal.

    Parameters
    ----------
    models : dict of str to estimator
        Models keyed by display name, e.g. from :func:`fly_models`.

    data : Bunch
        ``X_reference``, ``y_reference``, ``X_query``, ``y_query``, as
        returned by :func:`~skdroso.datasets.make_traversals` or
        :func:`~skdroso.datasets.load_traversal_pair`.

    tolerance : int
        Frame tolerance of PR-AUC and recall@1, in places.

    recall : {"matches", "queries"}, default="matches"
        Recall convention of the PR curve.

    fit : bool, default=True
        Fit every model on the reference traversal first; False scores
        models already fitted (their ``fit_s`` is None).

    progress : callable or None, default=None
        Called with a short message before and after each stage.

    Returns
    -------
    rows : list of dict
        One per model: ``method``, ``pr_auc``, ``recall_at_1``,
        ``recall_at_5`` and ``recall_at_10`` (None where the model has no
        more places than K), ``recall_at_100_precision``, ``fit_s``,
        ``ms_per_frame`` (one frame at a time, median), ``size_bytes`` and
        ``size_format`` (see :func:`model_size`).

    predictions : dict of str to tuple
        ``(y_pred, confidence)`` of the query traversal for each model, to
        draw the PR curves.
    """
    rows, predictions = [], {}
    for name, model in models.items():
        row = fit_and_score(
            model, data.X_reference, data.y_reference, data.X_query, data.y_query,
            tolerance=tolerance, recall=recall, fit=fit, name=name, progress=progress,
        )
        predictions[name] = row.pop("y_pred"), row.pop("confidence")
        size, size_format = model_size(model)
        rows.append({
            "method": name,
            **row,
            "ms_per_frame": ms_per_frame(model, data.X_query),
            "size_bytes": size,
            "size_format": size_format,
        })
    return rows, predictions


def fit_and_score(
    model, X_reference, y_reference, X_query, y_query, *, tolerance, recall="matches",
    ks=(5, 10), fit=True, name=None, progress=None,
):
    """Fit ``model`` on a reference traversal (optionally) and score it on a query.

    The one measurement behind ``skdroso demo`` and ``evaluate`` and the
    benchmark scripts: :func:`vpr_figures` of the query, with the fit time.

    Parameters
    ----------
    model : estimator
        Unfitted, or fitted when ``fit=False``.

    X_reference, y_reference : array-like or sequence of images, and labels
        The training traversal; unused when ``fit=False``.

    X_query, y_query : array-like or sequence of images, and labels
        The query traversal.

    tolerance : int
        Frame tolerance, in places.

    recall : {"matches", "queries"} or tuple of them, default="matches"
        Recall convention(s) of PR-AUC and R@100P, see :func:`vpr_figures`.

    ks : tuple of int, default=(5, 10)
        The K of the ``recall_at_K`` figures besides recall@1.

    fit : bool, default=True
        Fit on the reference first; False scores a fitted model.

    name : str, default=None
        Name of the model in the progress messages; its class name when None.

    progress : callable or None, default=None
        Called with a short message before and after each stage.

    Returns
    -------
    figures : dict
        Those of :func:`vpr_figures` and ``fit_s``, the seconds of the fit
        (None when ``fit=False``).

    Examples
    --------
    >>> from sklearn.neighbors import KNeighborsClassifier
    >>> from skdroso._bench import fit_and_score
    >>> route, places = [[0.0], [1.0], [2.0], [3.0]], [0, 1, 2, 3]
    >>> figures = fit_and_score(
    ...     KNeighborsClassifier(n_neighbors=1), route, places, [[0.1], [1.2], [2.9]],
    ...     [0, 1, 3], tolerance=0, recall=("matches", "queries"), ks=())
    >>> sorted(figures)[:4]
    ['confidence', 'fit_s', 'pr_auc_matches', 'pr_auc_queries']
    >>> figures["recall_at_1"], figures["pr_auc_queries"]
    (1.0, 1.0)
    """
    say = _progress_or_silent(progress)
    name = type(model).__name__ if name is None else name
    fit_s = _fit(name, model, X_reference, y_reference, say) if fit else None
    say(f"scoring {name} on {len(X_query)} queries ...")
    figures = vpr_figures(model, X_query, y_query, tolerance=tolerance, recall=recall, ks=ks)
    figures["fit_s"] = fit_s
    return figures


def vpr_figures(model, X, y, *, tolerance, recall="matches", ks=(5, 10)):
    """The figures VPR papers report, from one prediction of a fitted model.

    Parameters
    ----------
    model : fitted classifier or pipeline

    X : array-like or sequence of images
        Query images.

    y : array-like of shape (n_queries,)
        True place of each query.

    tolerance : int
        Frame tolerance, in places.

    recall : {"matches", "queries"} or tuple of them, default="matches"
        Recall convention of PR-AUC and R@100P; with a tuple, each figure
        once per convention, its key ending in ``_<convention>``
        (``pr_auc_matches``, ``pr_auc_queries``).

    ks : tuple of int, default=(5, 10)
        The K of the ``recall_at_K`` entries besides recall@1.

    Returns
    -------
    figures : dict
        ``recall_at_1``, ``recall_at_K`` for each K (None where the model has
        no more places than K: every place would be among the K best),
        ``recall_at_100_precision``, ``pr_auc``, and the ``y_pred`` and
        ``confidence`` they came from.

    Examples
    --------
    >>> import numpy as np
    >>> from sklearn.neighbors import KNeighborsClassifier
    >>> from skdroso._bench import vpr_figures
    >>> X, y = np.arange(8.0).reshape(-1, 1), np.arange(8)
    >>> model = KNeighborsClassifier(n_neighbors=1).fit(X, y)
    >>> figures = vpr_figures(model, X + 0.4, y, tolerance=0)
    >>> figures["recall_at_1"], figures["recall_at_10"], figures["pr_auc"]
    (1.0, None, 1.0)
    """
    y_pred, confidence, scores = predict_with_confidence(model, X, return_scores=True)
    figures = {"recall_at_1": recall_at_1(y, y_pred, tolerance=tolerance)}
    for k in ks:
        figures[f"recall_at_{k}"] = (
            recall_at_k(y, scores, k=k, tolerance=tolerance, labels=model.classes_)
            if k < scores.shape[1] else None
        )
    conventions = (recall,) if isinstance(recall, str) else tuple(recall)
    for convention in conventions:
        suffix = "" if isinstance(recall, str) else f"_{convention}"
        figures[f"recall_at_100_precision{suffix}"] = recall_at_100_precision(
            y, y_pred, confidence, tolerance=tolerance, recall=convention
        )
        figures[f"pr_auc{suffix}"] = sequential_pr_auc(
            y, y_pred, confidence, tolerance=tolerance, recall=convention
        )
    figures["y_pred"], figures["confidence"] = y_pred, confidence
    return figures


def resource_rows(
    n_places=1000, n_pixels=2048, *, n_estimators=64, random_state=0, n_jobs=None,
    progress=None, peers=True, noise=0.05,
):
    """Time, size and score the fly models as the paper did, beside their peers.

    The models are the bare classifiers (no image preprocessing) fitted on
    ``n_places`` random rows of ``n_pixels`` pixels, one row per place, and
    asked to predict the same rows with Gaussian noise added; the peers of
    :func:`peer_models` (a nearest neighbour, a bagging ensemble) are measured
    in the same run on the same rows.

    Parameters
    ----------
    n_places : int, default=1000
        Number of places (classes).

    n_pixels : int, default=2048
        Pixels per row (the paper's 64 x 32 images).

    n_estimators : int, default=64
        Members of the voting ensemble (and of the bagging peer).

    random_state : int, default=0
        Seed of the rows and of the models.

    n_jobs : int or None, default=None
        Parallel jobs of the ensembles' fits, and of the voting ensemble's
        batched prediction (its threads share the chunks of queries); the
        bagging peer predicts on one job (its processes would time their
        start-up).

    progress : callable or None, default=None
        Called with a short message before and after each fit.

    peers : bool, default=True
        Measure the peers of :func:`peer_models` too.

    noise : float, default=0.05
        Standard deviation of the noise on the query rows (pixels in [0, 1)).

    Returns
    -------
    rows : list of dict
        One per model: ``method``, ``fit_s``, ``ms_per_frame`` (one frame at a
        time, median), ``ms_per_frame_batched`` (all rows in one call, divided
        by their number), ``fps`` (frames per second one at a time),
        ``fps_batched``, ``size_mb`` (MB of 10**6 bytes, see :func:`model_size`),
        ``size_format``, ``recall_at_1`` and ``pr_auc`` (matches, no tolerance)
        of the noisy rows, and the paper's ``paper_ms``, ``paper_fps`` and
        ``paper_mb`` (None for the peers).

    Examples
    --------
    >>> from skdroso._bench import resource_rows
    >>> rows = resource_rows(20, 64, n_estimators=2)
    >>> [row["method"] for row in rows]  # doctest: +NORMALIZE_WHITESPACE
    ['FlyNet', 'DrosoNet', 'Voting (2)', '1-NN cosine (numpy)', 'sklearn 1-NN (brute)',
     'sklearn bagging (2)']
    >>> rows[2]["paper_mb"], rows[3]["paper_mb"]
    (12.16, None)
    """
    say = _progress_or_silent(progress)
    rng = np.random.default_rng(random_state)
    X = rng.random((n_places, n_pixels), dtype=np.float32)
    y = np.arange(n_places)
    X_query = X + np.float32(noise) * rng.standard_normal(X.shape, dtype=np.float32)
    models = fly_models(
        n_estimators=n_estimators, random_state=random_state, n_jobs=n_jobs, images=False
    )
    if peers:
        models.update(peer_models(
            n_estimators=n_estimators, n_components=min(192, n_pixels),
            random_state=random_state, n_jobs=n_jobs,
        ))
    rows = []
    for name, model in models.items():
        with warnings.catch_warnings():
            # the bagging's logistic regressions stop at _PEER_LR_ITER, as meant;
            # one image a place is the setting, not a regression problem
            warnings.simplefilter("ignore", ConvergenceWarning)
            warnings.filterwarnings("ignore", "The number of unique classes is greater")
            fit_s = _fit(name, model, X, y, say)
        if isinstance(model, BaggingClassifier):
            model.set_params(n_jobs=None)
        single = ms_per_frame(model, X_query, n_frames=50)
        _, batched = _timed(model.predict, X_query)
        size, size_format = model_size(model)
        figures = vpr_figures(model, X_query, y, tolerance=0, ks=())
        paper = PAPER_RESOURCES.get(name.split(" ")[0], {})
        rows.append({
            "method": name,
            "fit_s": fit_s,
            "ms_per_frame": single,
            "ms_per_frame_batched": 1e3 * batched / n_places,
            "fps": 1e3 / single,
            "fps_batched": n_places / batched,
            "size_mb": size / 1e6,
            "size_format": size_format,
            "recall_at_1": figures["recall_at_1"],
            "pr_auc": figures["pr_auc"],
            **{key: paper.get(key) for key in ("paper_ms", "paper_fps", "paper_mb")},
        })
    return rows


def markdown_table(rows, columns):
    """Format rows as a markdown table, numbers right-aligned.

    Parameters
    ----------
    rows : list of dict
        The values; a missing key or None prints as ``-``.

    columns : list of (key, header, format)
        Which values to show, under which header, with which format spec
        (``""`` for ``str``).

    Returns
    -------
    table : str
        Lines joined by newlines, without a final newline.

    Examples
    --------
    >>> from skdroso._bench import markdown_table
    >>> print(markdown_table([{"method": "DrosoNet", "auc": 0.5}, {"method": "FlyNet"}],
    ...                      [("method", "method", ""), ("auc", "PR-AUC", ".3f")]))
    | method   | PR-AUC |
    | -------- | -----: |
    | DrosoNet |  0.500 |
    | FlyNet   |      - |
    """
    cells = [
        ["-" if row.get(key) is None else format(row[key], spec)
         for key, _, spec in columns]
        for row in rows
    ]
    headers = [header for _, header, _ in columns]
    numeric = [bool(spec) for _, _, spec in columns]
    widths = [max(len(text) for text in column) for column in zip(headers, *cells)]

    def line(texts):
        padded = (
            text.rjust(width) if right else text.ljust(width)
            for text, width, right in zip(texts, widths, numeric)
        )
        return "| " + " | ".join(padded) + " |"

    rule = [
        "-" * (width - 1) + ":" if right else "-" * width
        for width, right in zip(widths, numeric)
    ]
    return "\n".join([line(headers), line(rule)] + [line(c) for c in cells])
