"""The ``skdroso`` command line: demo, evaluate, train, predict, tune and bench.

Every subcommand measures through :mod:`skdroso._bench` and prints one
markdown table; this module only parses options, reads folders and formats.
Errors a user can act on (a missing folder, an undecodable image, traversals
that cannot be paired) print ``skdroso: error: <message>`` and exit with
status 2, like argparse's own usage errors.
"""

import argparse
import os
import sys
import tempfile
import textwrap
import time
from importlib.util import find_spec
from pathlib import Path

import cv2
import numpy as np
from joblib import Memory
from sklearn.frozen import FrozenEstimator
from sklearn.model_selection import GridSearchCV
from sklearn.pipeline import Pipeline, make_pipeline
from threadpoolctl import threadpool_limits  # a dependency of scikit-learn

from . import __version__
from ._bench import evaluate_models, fly_models, markdown_table, resource_rows
from ._ensemble import VotingDrosoEnsemble
from ._core.kernels import available as kernels_available
from ._progress import Progress, _is_terminal
from .datasets import load_traversal, load_traversal_pair, make_traversals
from .datasets._synthetic import CONDITION_PRESETS
from .datasets._traversal import IMAGE_EXTENSIONS
from .metrics import make_sequential_pr_scorer
from .metrics._scorer import _predict_with_confidence
from .model_selection import TraversalSplit, refit_on_reference
from .preprocessing import ImagePreprocessor
from .sequence import SequenceMatcher

_RECALL = "matches"
_EVALUATION_COLUMNS = [
    ("method", "method", ""),
    ("recall_at_1", "recall@1", ".3f"),
    ("recall_at_5", "recall@5", ".3f"),
    ("recall_at_10", "recall@10", ".3f"),
    ("recall_at_100_precision", "R@100P", ".3f"),
    ("pr_auc", "PR-AUC", ".3f"),
    ("fit_s", "fit (s)", ".2f"),
    ("ms_per_frame", "ms/frame", ".2f"),
    ("size_kb", "size (kB)", ".1f"),
]
_RESOURCE_COLUMNS = [
    ("method", "method", ""),
    ("fit_s", "fit (s)", ".2f"),
    ("ms_per_frame", "ms/frame", ".2f"),
    ("ms_per_frame_batched", "ms/frame batched", ".3f"),
    ("fps", "FPS", ".0f"),
    ("fps_batched", "FPS batched", ".0f"),
    ("size_mb", "size (MB)", ".2f"),
    ("recall_at_1", "recall@1", ".3f"),
    ("pr_auc", "PR-AUC", ".3f"),
    ("paper_ms", "paper ms/frame", ".0f"),
    ("paper_fps", "paper FPS", ".0f"),
    ("paper_mb", "paper MB", ".2f"),
]
_MODEL_CHOICES = ("flynet", "drosonet", "ensemble")  # the order of fly_models
# evaluate's options that only shape the models it trains (unused with --model)
_TRAINING_DEFAULTS = {
    "n_estimators": 64, "vote_range": 0.5, "size": (64, 32), "patch_size": 8,
    "random_state": 0, "n_jobs": None,
}
_TUNING_METRICS = ("recall_at_1", "recall_at_5", "recall_at_100_precision", "pr_auc")
_EPILOG = """\
examples:
  skdroso demo                                  # synthetic route, about 10 s
  skdroso evaluate --reference ref/ --query query/ --tolerance 2
  skdroso train --reference ref/ --out corridor.skdroso --vote-range 0.5
  skdroso train --reference ref/ --out part.skdroso --places 0:50 --size 32x16 -v
  skdroso train --model corridor.skdroso --add-reference new_wing/
  skdroso predict --model corridor.skdroso query/ > places.tsv
  skdroso predict --model corridor.skdroso query/frame3.png
  skdroso tune --reference ref/ --query query/ --tolerance 2 --n-estimators 4,8
  skdroso bench --quick

Run "skdroso COMMAND --help" for the options of each command. recall@K: share
of queries with a correct place among their K best; R@100P: recall at 100%
precision (the most confident queries accepted before the first wrong match).
PR-AUC and R@100P use the "matches" recall convention of VPR-Bench and the paper
(recall = correct accepted / all correct matches); a match is correct when
|predicted - true| <= tolerance places (the paper's "within 3 frames" is
--tolerance 1). Progress is shown on a terminal (-v: always, -q: never).
"""


class CommandError(Exception):
    """A problem with the user's input, reported without a traceback."""


def _count(minimum):
    """An argparse type: an int of at least ``minimum``, with a message naming the bound."""

    def parse(text):
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected an integer, got '{text}'") from None
        if value < minimum:
            raise argparse.ArgumentTypeError(f"must be at least {minimum}, got {value}")
        return value

    parse.__name__ = f"integer >= {minimum}"
    return parse


def _n_jobs(text):
    value = _count(-(2**31))(text)
    if value == 0:
        raise argparse.ArgumentTypeError("0 jobs cannot run: use 1, or -1 for all cores")
    return value


def parse_vote_range(text):
    """Parse ``--vote-range``: an int (places), a float in (0, 1] or ``none``.

    Parameters
    ----------
    text : str

    Returns
    -------
    vote_range : int, float or None

    Examples
    --------
    >>> from skdroso._cli import parse_vote_range
    >>> parse_vote_range("3"), parse_vote_range("0.5"), parse_vote_range("none")
    (3, 0.5, None)
    """
    if text.strip().lower() == "none":
        return None
    try:
        return int(text)
    except ValueError:
        pass
    try:
        value = float(text)
    except ValueError:
        value = float("nan")
    if not 0 < value <= 1:
        raise argparse.ArgumentTypeError(
            "expected a number of places (an integer >= 0), a fraction of the "
            f"places in (0, 1] or 'none', got '{text}'"
        )
    return value


def parse_size(text):
    """Parse ``WIDTHxHEIGHT`` (pixels) into a tuple, e.g. ``64x32``.

    Parameters
    ----------
    text : str

    Returns
    -------
    size : tuple of (int, int)

    Examples
    --------
    >>> from skdroso._cli import parse_size
    >>> parse_size("64x32")
    (64, 32)
    """
    try:
        width, height = (int(part) for part in text.lower().split("x"))
    except ValueError:
        width = height = 0
    if width < 1 or height < 1:
        raise argparse.ArgumentTypeError(
            f"expected WIDTHxHEIGHT in pixels, e.g. 64x32, got '{text}'"
        )
    return width, height


def _patch_size(text):
    if text.strip().lower() in ("none", "0"):
        return None
    return _count(2)(text)


def _list_of(parse):
    """An argparse type: comma-separated values, each parsed by ``parse``."""

    def parse_list(text):
        return [parse(part.strip()) for part in text.split(",")]

    parse_list.__name__ = f"comma-separated {parse.__name__}"
    return parse_list


def parse_places(text):
    """Parse ``START:STOP`` (either may be left out) into a slice of places.

    Parameters
    ----------
    text : str

    Returns
    -------
    places : slice

    Examples
    --------
    >>> from skdroso._cli import parse_places
    >>> parse_places("1000:2000"), parse_places(":50")
    (slice(1000, 2000, None), slice(None, 50, None))
    """
    parts = text.split(":")
    try:
        if len(parts) != 2:
            raise ValueError
        start, stop = (int(p) if p.strip() else None for p in parts)
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"expected START:STOP with integer positions, e.g. 1000:2000, got '{text}'"
        ) from None
    if start is not None and stop is not None and stop <= start:
        raise argparse.ArgumentTypeError(
            f"selects no place: STOP must exceed START in '{text}'"
        )
    return slice(start, stop)


def _model_io():
    if find_spec("skdroso.io") is None:
        raise CommandError(
            "model files need skdroso.io, which this installation of skdroso lacks."
        )
    from . import io as model_io

    return model_io


def _load_model(path):
    if not Path(path).is_file():
        raise CommandError(f"model file not found or not a file: '{path}'.")
    model = _model_io().load(path)
    if not isinstance(model, (Pipeline, SequenceMatcher)):
        # a bare classifier takes rows of pixels; the default preprocessing makes them
        model = make_pipeline(ImagePreprocessor(), model)
    return model


def _display_name(model):
    if isinstance(model, SequenceMatcher):
        base = model.estimator_
        return _display_name(getattr(base, "estimator", base)) + " + sequence"
    final = model[-1] if isinstance(model, Pipeline) else model
    if isinstance(final, VotingDrosoEnsemble):
        return f"Voting ({final.n_estimators})"
    return type(final).__name__.removesuffix("Classifier")


def _progress(args):
    """A function that prints a stage message on stderr, silent with ``--quiet``."""
    if args.quiet:
        return lambda message: None
    return lambda message: print(f"skdroso: {message}", file=sys.stderr, flush=True)


def _show_progress(args):
    """Progress of long work: on a terminal by default, always with -v, never with -q."""
    if args.quiet:
        return False
    return args.verbose or _is_terminal(sys.stderr)


def _set_verbose(model, verbose):
    """Set ``verbose`` on the voting ensembles in ``model`` (pipelines, matchers)."""
    if isinstance(model, VotingDrosoEnsemble):
        model.verbose = verbose
    elif isinstance(model, Pipeline):
        for _, step in model.steps:
            _set_verbose(step, verbose)
    else:  # a SequenceMatcher, fitted or not, or a FrozenEstimator
        for name in ("estimator", "estimator_"):
            if getattr(model, name, None) is not None:
                _set_verbose(getattr(model, name), verbose)
    return model


def _with_progress(model, args):
    """``model`` with the ensemble's progress on when progress is shown."""
    return _set_verbose(model, 1) if _show_progress(args) else model


def _warn(message):
    print(f"skdroso: warning: {message}", file=sys.stderr, flush=True)


def _out_path(args, name):
    folder = Path(args.out_dir)
    if folder.exists() and not folder.is_dir():
        raise CommandError(f"--out-dir is not a folder: '{folder}'.")
    folder.mkdir(parents=True, exist_ok=True)
    return folder / name


def _plot_curves(y_true, predictions, *, tolerance, title, path):
    """Draw the PR curves of all models into one PNG; None without matplotlib."""
    if find_spec("matplotlib") is None:
        return None
    from matplotlib.figure import Figure

    from .metrics import SequentialPRDisplay

    figure = Figure(figsize=(6.4, 4.8))
    ax = figure.subplots()
    for name, (y_pred, confidence) in predictions.items():
        SequentialPRDisplay.from_predictions(
            y_true, y_pred, confidence, tolerance=tolerance, recall=_RECALL,
            name=name, ax=ax,
        )
    ax.legend(loc="best")  # the display's lower left often hides the curves
    ax.set_title(title)
    figure.savefig(path, dpi=120, bbox_inches="tight")
    return path


def _preprocessor(args):
    return ImagePreprocessor(size=args.size, patch_normalization=args.patch_size)


def _models(args):
    models = fly_models(
        n_estimators=args.n_estimators, random_state=args.random_state,
        n_jobs=args.n_jobs, vote_range=args.vote_range, preprocessor=_preprocessor(args),
        sequence_length=getattr(args, "sequence_length", None),
    )
    return {name: _with_progress(model, args) for name, model in models.items()}


def _with_sequence(model, sequence_length):
    """``model`` placing frames over ``sequence_length`` frames (None: as it is)."""
    if sequence_length is None:
        return model
    if isinstance(model, SequenceMatcher):
        return model.set_params(sequence_length=sequence_length)
    # a fitted model: the matcher reuses it as it is, FrozenEstimator.fit does nothing
    frozen = FrozenEstimator(model)
    return SequenceMatcher(frozen, sequence_length=sequence_length).fit(None, None)


def _sequence_note(args):
    if getattr(args, "sequence_length", None) is None:
        return ""
    return (
        f"+ sequence: places over the last {args.sequence_length} frames of the "
        "query in route order (skdroso.sequence.SequenceMatcher around the model "
        "above it, reusing its fit); its ms/frame is stream().update per frame.\n"
    )


def _evaluate_and_report(args, models, data, *, fit, title, figure_path):
    """Score the models, print the table with its conventions, draw the figure."""
    tolerance = args.tolerance
    rows, predictions = evaluate_models(
        models, data, tolerance=tolerance, recall=_RECALL, fit=fit,
        progress=_progress(args),
    )
    for row in rows:
        row["size_kb"] = row["size_bytes"] / 1e3
    size_format = rows[0]["size_format"]
    print(
        f"A match is correct when |predicted - true| <= {tolerance} place(s). "
        "recall@K: share of queries with a correct place among their K best "
        "(- where the model has no more than K places). R@100P: recall at 100% "
        "precision, the most confident queries accepted before the first wrong "
        "match. PR-AUC: area under the sequential PR curve. R@100P and PR-AUC use "
        f'the recall convention "{_RECALL}" (VPR-Bench and the paper: recall = '
        "correct accepted / all correct matches).\n"
        "ms/frame: predict on one image at a time (preprocessing included), median "
        f"of 15 frames. size: bytes of the {size_format} "
        f"{'file' if size_format == 'skdroso.io' else 'dump (skdroso.io not available)'}"
        " of the fitted pipeline, in kB (1000 bytes).\n"
        + _sequence_note(args)
    )
    print(markdown_table(rows, _EVALUATION_COLUMNS))
    written = _plot_curves(
        data.y_query, predictions, tolerance=tolerance, title=title, path=figure_path,
    )
    if written is None:
        print(
            "\nmatplotlib is not installed: no figure written "
            '(pip install "skdroso[plot]").'
        )
    else:
        print(f"\nPR curves written to {written}")
    return 0


def _cmd_demo(args):
    figure_path = _out_path(args, "skdroso_demo_pr.png")  # before the work
    _progress(args)(f"making {args.n_places} synthetic places ...")
    data = make_traversals(
        args.n_places, conditions=args.conditions, tolerance=args.tolerance,
        random_state=args.random_state,
    )
    print(
        f"skdroso demo: {args.n_places} synthetic places (make_traversals, conditions "
        f"'{args.conditions}', random_state {args.random_state}); each model is "
        "ImagePreprocessor + classifier, trained on the reference traversal and "
        "tested on the query traversal."
    )
    return _evaluate_and_report(
        args, _models(args), data, fit=True,
        title=f"skdroso demo: {args.n_places} synthetic places",
        figure_path=figure_path,
    )


def _choose_pairing(args):
    """The pairing to use and why: by name when every query name is a reference name."""
    if args.pairing != "auto":
        return args.pairing, "as asked"
    _, ref_names = load_traversal(args.reference, return_paths=True)
    _, query_names = load_traversal(args.query, return_paths=True)
    known = set(ref_names)
    unknown = [name for name in query_names if name not in known]
    if not unknown:
        return "name", "every query file name is a reference file name"
    if len(ref_names) == len(query_names):
        return "index", "file names differ, counts match"
    raise CommandError(
        f"cannot pair the query folder '{args.query}' with the reference folder "
        f"'{args.reference}': {len(unknown)} query file name(s) are not reference "
        f"names (e.g. '{unknown[0]}'), so pairing by name fails, and they hold "
        f"{len(query_names)} and {len(ref_names)} images, so pairing by index fails."
    )


def _read_pair(args):
    """The reference and query folders of ``args``, paired; the pairing and why."""
    pairing, why = _choose_pairing(args)
    _progress(args)(f"reading '{args.reference}' and '{args.query}' ...")
    data = load_traversal_pair(
        args.reference, args.query, pairing=pairing, places=args.places,
        pattern=args.pattern, tolerance=args.tolerance,
    )
    return data, pairing, why


def _warn_places_outside(model, y_query):
    """Warn when queries are of places the loaded model never learned."""
    final = model[-1] if isinstance(model, Pipeline) else model
    classes = getattr(final, "classes_", None)
    if classes is None:
        return
    outside = ~np.isin(y_query, classes)
    if outside.any():
        _warn(
            f"{int(outside.sum())} of {len(y_query)} queries are of places outside "
            f"the model's ({len(classes)} places, {classes[0]} .. {classes[-1]}): "
            "they can never be correct and lower every figure. Evaluate on the "
            "model's places with --places START:STOP (the --places it was trained "
            "with)."
        )


def _cmd_evaluate(args):
    figure_path = _out_path(args, "skdroso_evaluate_pr.png")  # before the work
    data, pairing, why = _read_pair(args)
    print(
        f"skdroso evaluate: {len(data.y_reference)} reference places from "
        f"'{args.reference}', {len(data.y_query)} queries from '{args.query}'; "
        f"paired by {pairing} ({why})."
    )
    if args.model is None:
        models = _models(args)
    else:
        model = _with_sequence(_load_model(args.model), args.sequence_length)
        ignored = [
            f"--{key.replace('_', '-')}" for key, default in _TRAINING_DEFAULTS.items()
            if getattr(args, key) != default
        ]
        if ignored:
            _warn(
                f"{', '.join(ignored)} ignored with --model: a loaded model is "
                "evaluated as it was trained."
            )
        _warn_places_outside(model, data.y_query)
        models = {_display_name(model): model}
        print(f"model: {args.model} (loaded, not refitted)")
    return _evaluate_and_report(
        args, models, data, fit=args.model is None,
        title=f"{Path(args.reference).name} -> {Path(args.query).name}",
        figure_path=figure_path,
    )


def _reference_places(args):
    """Images of the chosen reference places and their labels: positions in route order."""
    _, all_names = load_traversal(args.reference, pattern=args.pattern, return_paths=True)
    positions = range(len(all_names))[args.places or slice(None)]
    if len(positions) == 0:
        raise CommandError(
            f"--places {args.places.start}:{args.places.stop} selects none of the "
            f"{len(all_names)} images of '{args.reference}'."
        )
    images, names = load_traversal(
        args.reference, pattern=args.pattern, places=args.places
    )
    return images, names, list(positions)


def _cmd_train(args):
    if args.add_reference is not None:
        return _cmd_grow(args)
    kind = "ensemble" if args.model is None else args.model
    missing = [option for option, value in (("--reference", args.reference),
                                            ("--out", args.out)) if value is None]
    if missing:
        raise CommandError(
            f"train needs {' and '.join(missing)} (or --model FILE --add-reference DIR"
            " to grow a saved model)."
        )
    if kind not in _MODEL_CHOICES:
        raise CommandError(
            f"--model must be one of {', '.join(_MODEL_CHOICES)} to fit a new model,"
            f" got '{kind}'; to grow the model saved in a file, add --add-reference DIR."
        )
    model_io = _model_io()
    model_io._check_destination(args.out)  # a typo in --out costs no training
    images, names, places = _reference_places(args)
    name, model = list(_models(args).items())[_MODEL_CHOICES.index(kind)]
    if args.sequence_length is not None:
        model = SequenceMatcher(model, sequence_length=args.sequence_length)
        name = f"{name} + sequence ({args.sequence_length} frames)"
    _progress(args)(f"fitting {name} on {len(images)} places from '{args.reference}' ...")
    start = time.perf_counter()
    model.fit(images, places)
    seconds = time.perf_counter() - start
    model_io.save(model, args.out)  # the file keeps no verbose nor n_jobs
    print(
        f"{name} fitted on {len(images)} places ({names[0]} .. {names[-1]} = places "
        f"{places[0]} .. {places[-1]}) in {seconds:.2f} s; saved to {args.out} "
        f"({Path(args.out).stat().st_size} bytes)."
    )
    return 0


def _cmd_grow(args):
    """``train --model FILE --add-reference DIR``: append the folder's images as new places."""
    if args.model is None or args.reference is not None:
        raise CommandError(
            "--add-reference grows a saved model: give it with --model FILE (the model"
            " to grow) and without --reference (which fits a new model)."
        )
    model_io = _model_io()
    if not Path(args.model).is_file():
        raise CommandError(
            f"model file not found or not a file: '{args.model}' (with --add-reference,"
            " --model is the file of the model to grow)."
        )
    saved = model_io.load(args.model)
    # a sequence model (train --sequence-length) grows its base model
    model = saved.estimator_ if isinstance(saved, SequenceMatcher) else saved
    if type(model).__name__ == "FrozenEstimator":
        model = model.estimator
    final = model[-1] if isinstance(model, Pipeline) else model
    if not hasattr(final, "partial_fit"):
        raise CommandError(
            f"'{args.model}' holds a {type(final).__name__}, which cannot add places."
        )
    places = final.classes_
    if places.dtype.kind not in "iu":
        raise CommandError(
            f"'{args.model}' labels its places {places[:3].tolist()}..., not by route"
            " position as 'skdroso train' does, so the new places have no labels to"
            " continue; grow it in Python with partial_fit and labels of your own."
        )
    out = args.model if args.out is None else args.out
    model_io._check_destination(out)  # a typo in --out costs no training
    images, names = load_traversal(args.add_reference, pattern=args.pattern)
    first = int(places[-1]) + 1
    labels = list(range(first, first + len(images)))
    if isinstance(model, Pipeline):
        X = model[:-1].transform(images)
    else:  # a bare classifier takes the rows of the default preprocessing
        X = ImagePreprocessor().fit_transform(images)
    name = _display_name(model)
    _progress(args)(
        f"adding {len(images)} places from '{args.add_reference}' to {name} ..."
    )
    if args.n_jobs is not None and "n_jobs" in final.get_params():
        final.set_params(n_jobs=args.n_jobs)  # for this run: files keep no n_jobs
    start = time.perf_counter()
    final.partial_fit(X, labels)
    seconds = time.perf_counter() - start
    if isinstance(saved, SequenceMatcher):
        saved.classes_ = final.classes_
    model_io.save(saved, out)
    print(
        f"{name} grown from {len(places)} to {len(final.classes_)} places ({names[0]} .."
        f" {names[-1]} = places {first} .. {labels[-1]}) in {seconds:.2f} s; saved to"
        f" {out} ({Path(out).stat().st_size} bytes)."
    )
    return 0


def _images_to_place(args):
    """The images of ``predict``'s argument and their names: a folder, or one image file."""
    path = Path(args.images)
    if path.is_file() and path.suffix.lower() in IMAGE_EXTENSIONS:
        if args.pattern is not None:
            raise CommandError("--pattern selects files of a folder; got one file.")
        if cv2.imread(str(path), cv2.IMREAD_UNCHANGED) is None:
            raise CommandError(f"image file cannot be decoded by OpenCV: '{path}'.")
        # the path, read by the model's preprocessing as in training (RGB order)
        return [str(path)], [path.name]
    return load_traversal(path, pattern=args.pattern)


def _cmd_predict(args):
    model = _with_sequence(_load_model(args.model), args.sequence_length)
    images, names = _images_to_place(args)
    places, confidence = _predict_with_confidence(model, images)
    for name, place, score in zip(names, places, confidence):
        print(f"{name}\t{place}\t{score:.6g}")
    return 0


class _CountingScorer:
    """A scorer that advances a progress count each time it scores a candidate."""

    def __init__(self, scorer, progress):
        self.scorer = scorer
        self.progress = progress

    def __call__(self, estimator, X, y):
        score = self.scorer(estimator, X, y)
        self.progress.update()
        return score


def _tuning_scorers(tolerance, n_places):
    scorers = {"recall_at_1": make_sequential_pr_scorer(tolerance=tolerance,
                                                         metric="recall_at_1")}
    if n_places > 5:
        scorers["recall_at_5"] = make_sequential_pr_scorer(
            tolerance=tolerance, metric="recall_at_k", k=5
        )
    scorers["recall_at_100_precision"] = make_sequential_pr_scorer(
        tolerance=tolerance, recall=_RECALL, metric="recall_at_100_precision"
    )
    scorers["pr_auc"] = make_sequential_pr_scorer(tolerance=tolerance, recall=_RECALL)
    return scorers


def _cmd_tune(args):
    if args.out is not None:
        _model_io()._check_destination(args.out)  # a typo in --out costs no search
    data, pairing, why = _read_pair(args)
    n_reference = len(data.y_reference)
    grid = {"n_estimators": args.n_estimators, "vote_range": args.vote_range}
    n_candidates = len(args.n_estimators) * len(args.vote_range)
    print(
        f"skdroso tune: {n_reference} reference places from '{args.reference}', "
        f"{len(data.y_query)} queries from '{args.query}' (paired by {pairing}, "
        f"{why}); {n_candidates} settings of the voting ensemble, trained on the "
        "reference and scored on the query (TraversalSplit), members cached so "
        f"each is trained once; the best by {args.refit} is chosen.\n"
    )
    preprocessor = _preprocessor(args)
    _progress(args)("preprocessing the images ...")
    X = preprocessor.fit_transform(list(data.X_reference) + list(data.X_query))
    y = np.concatenate([data.y_reference, data.y_query])
    scorers = _tuning_scorers(args.tolerance, n_reference)
    if args.refit not in scorers:
        raise CommandError(f"--refit {args.refit} needs more than 5 places.")
    last = list(scorers)[-1]
    with tempfile.TemporaryDirectory(prefix="skdroso-tune-") as cache, Progress(
        n_candidates, "skdroso: settings scored", enabled=_show_progress(args)
    ) as progress:
        scorers[last] = _CountingScorer(scorers[last], progress)
        ensemble = VotingDrosoEnsemble(
            random_state=args.random_state, n_jobs=args.n_jobs,
            memory=Memory(cache, verbose=0),
        )
        search = GridSearchCV(
            ensemble, grid, cv=TraversalSplit(n_reference=n_reference),
            scoring=scorers, refit=False, error_score="raise",
        ).fit(X, y)
        results = search.cv_results_
        rows = [
            {
                "n_estimators": params["n_estimators"],
                "vote_range": str(params["vote_range"]).lower(),
                **{key: results[f"mean_test_{key}"][i] for key in scorers},
                "rank": int(results[f"rank_test_{args.refit}"][i]),
            }
            for i, params in enumerate(results["params"])
        ]
        best = results["params"][int(np.argmin(results[f"rank_test_{args.refit}"]))]
        model = None
        if args.out is not None:
            _progress(args)("fitting the chosen setting on the reference ...")
            model = make_pipeline(preprocessor, refit_on_reference(
                search, X, y, metric=args.refit
            ))
    columns = [("n_estimators", "members", "d"), ("vote_range", "vote range", "")] + [
        column for column in _EVALUATION_COLUMNS if column[0] in scorers
    ] + [("rank", f"rank ({args.refit})", "d")]
    print(
        f"tolerance {args.tolerance} place(s); R@100P and PR-AUC in the recall "
        f'convention "{_RECALL}".\n'
    )
    print(markdown_table(rows, columns))
    vote_range = str(best["vote_range"]).lower()
    size = "x".join(map(str, args.size))
    patch = "none" if args.patch_size is None else args.patch_size
    print(
        f"\nbest by {args.refit}: {best['n_estimators']} members, vote range "
        f"{vote_range}. The same model from the reference alone:\n"
        f"  skdroso train --reference {args.reference} --out MODEL --n-estimators "
        f"{best['n_estimators']} --vote-range {vote_range} --size {size} "
        f"--patch-size {patch} --random-state {args.random_state}"
        + (f" --places {args.places.start or ''}:{args.places.stop or ''}"
           if args.places is not None else "")
    )
    if model is not None:
        _model_io().save(model, args.out)
        print(f"saved to {args.out} ({Path(args.out).stat().st_size} bytes)")
    return 0


def _cmd_bench(args):
    quick = (200, 2048, 8) if args.quick else (1000, 2048, 64)
    n_places, n_pixels, n_estimators = (
        given if given is not None else default
        for given, default in zip((args.n_places, args.n_pixels, args.n_estimators), quick)
    )
    rows = resource_rows(
        n_places, n_pixels, n_estimators=n_estimators, random_state=args.random_state,
        n_jobs=args.n_jobs, progress=_progress(args), peers=not args.no_peers,
    )
    print(
        f"skdroso bench: {n_places} places x {n_pixels} pixels of random rows, bare "
        f"classifiers (no image preprocessing), {n_estimators} voting members"
        + ("" if args.no_peers else
           f", beside a nearest neighbour and scikit-learn's bagging of {n_estimators}")
        + ". ms/frame: predict one row at a time, median of 50; batched: all rows in one "
        "call, per row. size: bytes of the skdroso.io file (pickle for scikit-learn "
        "models) / 10**6. recall@1 and PR-AUC: the rows with noise (sd 0.05) as "
        "queries.\n"
        "paper: Arcanjo et al. (2022), table \"Inference times and memory usage "
        "comparison\" (Ryzen 7 4000 CPU, 1000 places, 64 members).\n"
        + (
            "Compiled kernels in use.\n"
            if kernels_available()
            else "The compiled kernels did not build (no C compiler at install):"
            " numpy and scipy run inference, slower, with the same results.\n"
        )
    )
    print(markdown_table(rows, _RESOURCE_COLUMNS))
    return 0


def _add_model_options(
    parser, *, n_estimators=_TRAINING_DEFAULTS["n_estimators"],
    n_estimators_help="default 64, as in the paper",
    random_state_help="Seed of every model (default 0).",
):
    parser.add_argument(
        "--n-estimators", type=_count(1), default=n_estimators, metavar="N",
        help=f"Members of the voting ensemble ({n_estimators_help}).",
    )
    parser.add_argument(
        "--random-state", type=int, default=_TRAINING_DEFAULTS["random_state"],
        metavar="SEED", help=random_state_help
    )
    parser.add_argument(
        "--n-jobs", type=_n_jobs, default=None, metavar="N",
        help="Parallel jobs for the ensemble's fit (joblib; -1 = all cores; "
        "default 1). At most one per member; a small map is fitted in one thread "
        "whatever N, where workers would cost more to start than the work.",
    )


def _add_vote_range(parser):
    parser.add_argument(
        "--vote-range", type=parse_vote_range, default=_TRAINING_DEFAULTS["vote_range"],
        metavar="R",
        help="Vote range of the ensemble: a number of places (an integer, 0 = "
        "each member votes for its best place only), a fraction of the places in "
        "(0, 1] (default 0.5, the paper's), or 'none' (an unbounded soft vote).",
    )


def _add_preprocessing_options(parser):
    parser.add_argument(
        "--size", type=parse_size, default=_TRAINING_DEFAULTS["size"], metavar="WxH",
        help="Size the images are resized to, in pixels (default 64x32 = 2048 "
        "pixels, the paper's).",
    )
    parser.add_argument(
        "--patch-size", type=_patch_size, default=_TRAINING_DEFAULTS["patch_size"],
        metavar="P",
        help="Patch normalisation: each P x P patch of the resized image gets "
        "zero mean and unit variance (default 8; 'none' turns it off).",
    )


def _add_pattern(parser):
    parser.add_argument(
        "--pattern", metavar="GLOB",
        help="Take only the files whose names match GLOB (case-sensitive), e.g. "
        "'*.png'; default: every file with an image extension.",
    )


def _add_places(parser, what):
    parser.add_argument(
        "--places", type=parse_places, metavar="START:STOP",
        help="Reference places to use, by position in route order, e.g. 1000:2000 "
        f"(either end may be left out){what}. Default: all.",
    )


def _add_sequence_length(parser, default=None, what=""):
    parser.add_argument(
        "--sequence-length", type=_count(1), default=default, metavar="L",
        help="Place each frame by the best line through the scores of the last L "
        "frames, the images in route order (skdroso.sequence.SequenceMatcher; 1 is "
        f"the model alone){what}.",
    )


def _add_reference(parser, required=True):
    parser.add_argument(
        "--reference", required=required, metavar="DIR",
        help="Folder of reference images, one per place, in route order (natural "
        "sort of the file names: img2 before img10).",
    )


def _add_common(parser):
    chatter = parser.add_mutually_exclusive_group()
    chatter.add_argument(
        "-q", "--quiet", action="store_true",
        help="Print no progress on stderr.",
    )
    chatter.add_argument(
        "-v", "--verbose", action="store_true",
        help="Show the progress of long work (members fitted out of n, candidates "
        "scored) even when stderr is not a terminal; by default it is shown on a "
        "terminal only, so that logs stay clean.",
    )


def _add_out_dir(parser, figure):
    parser.add_argument(
        "--out-dir", default=".", metavar="DIR",
        help=f"Folder for the PR figure '{figure}' (created if missing; default: "
        "the current folder). The figure needs matplotlib; without it, only the "
        "table is printed.",
    )


def _subparser(subparsers, name, summary, description, func):
    parser = subparsers.add_parser(
        name, help=summary, description=textwrap.fill(description, 79), epilog=_EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.set_defaults(func=func)
    _add_common(parser)
    return parser


def build_parser():
    """The argument parser of ``skdroso`` with its six subcommands.

    Returns
    -------
    parser : argparse.ArgumentParser
    """
    parser = argparse.ArgumentParser(
        prog="skdroso",
        description=textwrap.fill(
            "Fly-inspired visual place recognition: train and evaluate FlyNet, "
            "DrosoNet and the voting ensemble of DrosoNets (Arcanjo et al., 2022) "
            "on synthetic or real traversals.", 79,
        ),
        epilog=_EPILOG, formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument("--version", action="version", version=f"skdroso {__version__}")
    subparsers = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)

    demo = _subparser(
        subparsers, "demo", "train and compare the three models on a synthetic route",
        "Train FlyNet, DrosoNet and the voting ensemble on a synthetic reference "
        "traversal (crops along a camera path over the photographs that ship with "
        "scikit-learn), test them on the query traversal of the same places under "
        "changed light, contrast, blur, noise and viewpoint, print a table (recall@1, "
        "recall@5, recall@10, R@100P, PR-AUC, fit time, ms per frame, model size) "
        "and draw the PR curves. With the defaults it takes about 10 s on two cores.",
        _cmd_demo,
    )
    demo.add_argument(
        "--n-places", type=_count(2), default=200, metavar="N",
        help="Number of places of the synthetic route (default 200).",
    )
    demo.add_argument(
        "--conditions", choices=sorted(CONDITION_PRESETS), default="default",
        help="How the query differs from the reference (default 'default'; see "
        "skdroso.datasets.make_traversals).",
    )
    demo.add_argument(
        "--tolerance", type=_count(0), default=1, metavar="N",
        help="Frame tolerance in places: a match is correct when |predicted - true| "
        "<= N (default 1, the paper's 'within 3 frames').",
    )
    _add_model_options(
        demo,
        random_state_help="Seed of the query's changes and of every model (default 0).",
    )
    _add_vote_range(demo)
    _add_preprocessing_options(demo)
    _add_sequence_length(
        demo, default=10, what=", for the table's 'Voting (N) + sequence' row (default 10)"
    )
    _add_out_dir(demo, "skdroso_demo_pr.png")

    evaluate = _subparser(
        subparsers, "evaluate", "the demo's table for two folders of real images",
        "Read a reference and a query folder of images (route order = natural sort "
        "of the file names), pair the query images with reference places, train the "
        "three models on the reference (or load one with --model), and print the "
        "demo's table and PR figure for the query.",
        _cmd_evaluate,
    )
    _add_reference(evaluate)
    evaluate.add_argument(
        "--query", required=True, metavar="DIR", help="Folder of query images."
    )
    evaluate.add_argument(
        "--tolerance", type=_count(0), required=True, metavar="N",
        help="Frame tolerance in places: a match is correct when |predicted - true| "
        "<= N (the paper's 'within 3 frames' is 1; Corridor usually uses 2).",
    )
    evaluate.add_argument(
        "--model", metavar="FILE",
        help="Evaluate this model file (from 'skdroso train' or skdroso.io.save) "
        "instead of training the three models.",
    )
    evaluate.add_argument(
        "--pairing", choices=("auto", "name", "index"), default="auto",
        help="How query images are matched to places: 'name' (same file name, e.g. "
        "Nordland), 'index' (same position in route order, e.g. Corridor), or "
        "'auto' (default): by name when every query file name is a reference file "
        "name, else by index when the folders hold as many images. The choice is "
        "printed.",
    )
    _add_places(evaluate, "; only the paired query images are used")
    _add_pattern(evaluate)
    _add_model_options(evaluate)
    _add_vote_range(evaluate)
    _add_preprocessing_options(evaluate)
    _add_sequence_length(
        evaluate, what=": adds a 'Voting (N) + sequence' row, or applies to the model "
        "of --model (default: the stored length of a sequence model, else none)",
    )
    _add_out_dir(evaluate, "skdroso_evaluate_pr.png")

    train = _subparser(
        subparsers, "train", "fit a model on a reference folder and save it",
        "Fit ImagePreprocessor + a model on the images of a reference folder, one "
        "place per image, labelled by position in route order (0, 1, ...; with "
        "--places 1000:2000, places 1000 .. 1999), and save the pipeline with "
        "skdroso.io.save. The options reproduce a tuned model: the settings of "
        "'skdroso tune' or of a GridSearchCV map to --n-estimators, --vote-range, "
        "--size and --patch-size. With --model FILE --add-reference DIR, "
        "grow a saved model instead: the images of DIR become new places after its "
        "last one, in route order, learned without retraining the known places "
        "(partial_fit).",
        _cmd_train,
    )
    _add_reference(train, required=False)
    train.add_argument(
        "--out", metavar="FILE",
        help="Model file to write (required to fit; when growing, default: "
        "overwrite the --model file, which is replaced only once the new one is "
        "complete).",
    )
    train.add_argument(
        "--model", metavar="{" + ",".join(_MODEL_CHOICES) + "} or FILE",
        help="Which model to fit (default 'ensemble', the voting ensemble); with "
        "--add-reference, the model file to grow.",
    )
    train.add_argument(
        "--add-reference", metavar="DIR",
        help="Folder of images of new places, after the model's last place in route "
        "order (natural sort of the file names), to add to the --model file.",
    )
    _add_places(train, "; the labels stay their positions in the whole route")
    _add_pattern(train)
    _add_model_options(train)
    _add_vote_range(train)
    _add_preprocessing_options(train)
    _add_sequence_length(
        train, what=": the saved model is a SequenceMatcher of that length, which "
        "'predict' and 'evaluate --model' use (default: none)",
    )

    predict = _subparser(
        subparsers, "predict", "predict the place of every image of a folder, or of one image",
        "Load a model file and print one line per image of PATH (a folder, in "
        "route order, or one image file): file name, place (the position of the "
        "reference image it matches, as labelled by 'skdroso train') and "
        "confidence (the best decision score), separated by tabs. The model file "
        "holds its preprocessing: the images are resized and normalised as in "
        "training.",
        _cmd_predict,
    )
    predict.add_argument(
        "--model", required=True, metavar="FILE", help="Model file to load."
    )
    _add_pattern(predict)
    predict.add_argument(
        "images", metavar="PATH", help="Folder of images, or one image file, to place."
    )

    _add_sequence_length(
        predict, what=": the folder is one traversal in route order (default: the "
        "stored length of a sequence model, else none)",
    )

    tune = _subparser(
        subparsers, "tune", "grid-search the ensemble's members and vote range",
        "Grid-search the voting ensemble's number of members and vote range on "
        "a reference and a query folder: every setting is trained on the "
        "reference and scored on the query (recall@1, recall@5, R@100P, PR-AUC), "
        "with a cache so that each member is trained once. Prints the table of "
        "settings, the best by --refit, and the 'skdroso train' command that "
        "fits it; --out also saves it, fitted on the reference only.",
        _cmd_tune,
    )
    _add_reference(tune)
    tune.add_argument("--query", required=True, metavar="DIR", help="Folder of query images.")
    tune.add_argument(
        "--tolerance", type=_count(0), required=True, metavar="N",
        help="Frame tolerance in places (see 'skdroso evaluate --help').",
    )
    tune.add_argument(
        "--n-estimators", type=_list_of(_count(1)), default=[16, 32, 64],
        metavar="N,N,...", help="Numbers of members to try (default 16,32,64).",
    )
    tune.add_argument(
        "--vote-range", type=_list_of(parse_vote_range), default=[0, 0.1, 0.5, None],
        metavar="R,R,...",
        help="Vote ranges to try, each as for 'skdroso train' (default "
        "0,0.1,0.5,none).",
    )
    tune.add_argument(
        "--refit", choices=_TUNING_METRICS, default="recall_at_1",
        help="The figure the chosen setting is best at (default recall_at_1: "
        "the share of queries placed correctly, what a robot that acts on every "
        "match needs; recall_at_100_precision for loop closure with no false "
        "match; pr_auc, the paper's figure, rewards confident rankings over "
        "correct places).",
    )
    tune.add_argument(
        "--out", metavar="FILE",
        help="Also save the chosen setting, fitted on the reference only.",
    )
    tune.add_argument(
        "--pairing", choices=("auto", "name", "index"), default="auto",
        help="How query images are matched to places (see 'skdroso evaluate --help').",
    )
    _add_places(tune, "; only the paired query images are used")
    _add_pattern(tune)
    tune.add_argument(
        "--random-state", type=int, default=0, metavar="SEED",
        help="Seed of the ensemble (default 0).",
    )
    tune.add_argument(
        "--n-jobs", type=_n_jobs, default=None, metavar="N",
        help="Parallel jobs for the members' fits (default 1).",
    )
    _add_preprocessing_options(tune)

    bench = _subparser(
        subparsers, "bench", "time and size the three models beside the paper's figures",
        "Fit FlyNet, DrosoNet and the voting ensemble on random rows (one per "
        "place) and print fit time, prediction time per frame (one at a time and "
        "batched), frames per second and model size, beside the paper's figures "
        "(FlyNet 1 ms / 0.26 MB, DrosoNet 1 ms / 0.19 MB, Voting 30 ms / 12.16 MB). "
        "The defaults (1000 places, 2048 pixels, 64 members) match the paper and "
        "take about two minutes on two cores (half a minute with --no-peers); "
        "a nearest neighbour and scikit-learn's bagging are measured beside them.",
        _cmd_bench,
    )
    bench.add_argument(
        "--quick", action="store_true",
        help="Smaller defaults: 200 places, 8 members (a few seconds).",
    )
    bench.add_argument(
        "--no-peers", action="store_true",
        help="Skip the peers (a numpy cosine 1-NN, scikit-learn's 1-NN and a bagging of "
        "random projections and logistic regressions); the bagging's fit takes most "
        "of a full run.",
    )
    bench.add_argument(
        "--n-places", type=_count(2), metavar="N",
        help="Number of places (default 1000; 200 with --quick).",
    )
    bench.add_argument(
        "--n-pixels", type=_count(1), metavar="N",
        help="Pixels per row (default 2048, a 64 x 32 image).",
    )
    _add_model_options(
        bench, n_estimators=None, n_estimators_help="default 64; 8 with --quick",
        random_state_help="Seed of the rows and of the models (default 0).",
    )
    return parser


def main(argv=None):
    """Run the ``skdroso`` command line.

    Parameters
    ----------
    argv : list of str, default=None
        The arguments after the program name; ``sys.argv[1:]`` when None.

    Returns
    -------
    status : int
        0 on success, 2 for an error in the input (printed to stderr as
        ``skdroso: error: <message>``), 1 when the reader of the output
        closed it early, 130 when interrupted.
    """
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        # The matrices here are small (192 neurons x places): on a busy 2-core
        # machine, BLAS threads made the demo 7x slower (72 s against 10 s).
        with threadpool_limits(limits=1, user_api="blas"):
            return args.func(args)
    except BrokenPipeError:
        # the reader (e.g. ``head``) stopped early: not an error of the input
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 1
    except (CommandError, OSError, ValueError) as exc:
        print(f"skdroso: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("skdroso: interrupted", file=sys.stderr)
        return 130
