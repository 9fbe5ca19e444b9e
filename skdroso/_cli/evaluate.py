"""``skdroso demo`` and ``skdroso evaluate``: the table of figures and the PR curves."""

from importlib.util import find_spec
from pathlib import Path

import numpy as np
from sklearn.pipeline import Pipeline

from .._bench import evaluate_models, markdown_table
from ..datasets import condition_presets, make_traversals
from .common import (
    EVALUATION_COLUMNS,
    RECALL,
    command_models,
    display_name,
    load_model,
    out_path,
    read_pair,
    stage_messages,
    warn,
    with_sequence,
)
from .options import (
    TRAINING_DEFAULTS,
    add_out_dir,
    add_pattern,
    add_places,
    add_reference,
    add_sequence_length,
    add_training_options,
    count,
    subparser,
)


def _plot_curves(y_true, predictions, *, tolerance, title, path):
    """Draw the PR curves of all models into one PNG; None without matplotlib."""
    if find_spec("matplotlib") is None:
        return None
    from matplotlib.figure import Figure

    from ..metrics import SequentialPRDisplay

    figure = Figure(figsize=(6.4, 4.8))
    ax = figure.subplots()
    for name, (y_pred, confidence) in predictions.items():
        SequentialPRDisplay.from_predictions(
            y_true, y_pred, confidence, tolerance=tolerance, recall=RECALL,
            name=name, ax=ax,
        )
    ax.legend(loc="best")  # the display's lower left often hides the curves
    ax.set_title(title)
    figure.savefig(path, dpi=120, bbox_inches="tight")
    return path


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
        models, data, tolerance=tolerance, recall=RECALL, fit=fit,
        progress=stage_messages(args),
    )
    for row in rows:
        row["size_kb"] = row["size_bytes"] / 1e3
    print(
        f"A match is correct when |predicted - true| <= {tolerance} place(s). "
        "recall@K: share of queries with a correct place among their K best "
        "(- where the model has no more than K places). R@100P: recall at 100% "
        "precision, the most confident queries accepted before the first wrong "
        "match. PR-AUC: area under the sequential PR curve. R@100P and PR-AUC use "
        f'the recall convention "{RECALL}" (VPR-Bench and the paper: recall = '
        "correct accepted / all correct matches).\n"
        "ms/frame: predict on one image at a time (preprocessing included), median "
        "of 15 frames. size: bytes of the skdroso.io file of the fitted pipeline "
        "(a pickle for a model that format does not store), in kB (1000 bytes).\n"
        + _sequence_note(args)
    )
    print(markdown_table(rows, EVALUATION_COLUMNS))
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


def run_demo(args):
    figure_path = out_path(args, "skdroso_demo_pr.png")  # before the work
    stage_messages(args)(f"making {args.n_places} synthetic places ...")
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
        args, command_models(args), data, fit=True,
        title=f"skdroso demo: {args.n_places} synthetic places",
        figure_path=figure_path,
    )


def _warn_places_outside(model, y_query):
    """Warn when queries are of places the loaded model never learned."""
    final = model[-1] if isinstance(model, Pipeline) else model
    classes = getattr(final, "classes_", None)
    if classes is None:
        return
    outside = ~np.isin(y_query, classes)
    if outside.any():
        warn(
            f"{int(outside.sum())} of {len(y_query)} queries are of places outside "
            f"the model's ({len(classes)} places, {classes[0]} .. {classes[-1]}): "
            "they can never be correct and lower every figure. Evaluate on the "
            "model's places with --places START:STOP (the --places it was trained "
            "with)."
        )


def run_evaluate(args):
    figure_path = out_path(args, "skdroso_evaluate_pr.png")  # before the work
    data, pairing, why = read_pair(args)
    print(
        f"skdroso evaluate: {len(data.y_reference)} reference places from "
        f"'{args.reference}', {len(data.y_query)} queries from '{args.query}'; "
        f"paired by {pairing} ({why})."
    )
    if args.model is None:
        models = command_models(args)
    else:
        model = with_sequence(load_model(args.model), args.sequence_length)
        ignored = [
            f"--{key.replace('_', '-')}" for key, default in TRAINING_DEFAULTS.items()
            if getattr(args, key) != default
        ]
        if ignored:
            warn(
                f"{', '.join(ignored)} ignored with --model: a loaded model is "
                "evaluated as it was trained."
            )
        _warn_places_outside(model, data.y_query)
        models = {display_name(model): model}
        print(f"model: {args.model} (loaded, not refitted)")
    return _evaluate_and_report(
        args, models, data, fit=args.model is None,
        title=f"{Path(args.reference).name} -> {Path(args.query).name}",
        figure_path=figure_path,
    )


def add_demo_parser(subparsers):
    """The ``demo`` command's parser."""
    demo = subparser(
        subparsers, "demo", "train and compare the three models on a synthetic route",
        "Train FlyNet, DrosoNet and the voting ensemble on a synthetic reference "
        "traversal (crops along a camera path over the photographs that ship with "
        "scikit-learn), test them on the query traversal of the same places under "
        "changed light, contrast, blur, noise and viewpoint, print a table (recall@1, "
        "recall@5, recall@10, R@100P, PR-AUC, fit time, ms per frame, model size) "
        "and draw the PR curves. With the defaults it takes about 10 s on two cores.",
        run_demo,
    )
    demo.add_argument(
        "--n-places", type=count(2), default=200, metavar="N",
        help="Number of places of the synthetic route (default 200).",
    )
    demo.add_argument(
        "--conditions", choices=sorted(condition_presets()), default="default",
        help="How the query differs from the reference (default 'default'; see "
        "skdroso.datasets.make_traversals).",
    )
    demo.add_argument(
        "--tolerance", type=count(0), default=1, metavar="N",
        help="Frame tolerance in places: a match is correct when |predicted - true| "
        "<= N (default 1, the paper's 'within 3 frames').",
    )
    add_training_options(
        demo,
        random_state_help="Seed of the query's changes and of every model (default 0).",
    )
    add_sequence_length(
        demo, default=10, what=", for the table's 'Voting (N) + sequence' row (default 10)"
    )
    add_out_dir(demo, "skdroso_demo_pr.png")


def add_evaluate_parser(subparsers):
    """The ``evaluate`` command's parser."""
    evaluate = subparser(
        subparsers, "evaluate", "the demo's table for two folders of real images",
        "Read a reference and a query folder of images (route order = natural sort "
        "of the file names), pair the query images with reference places, train the "
        "three models on the reference (or load one with --model), and print the "
        "demo's table and PR figure for the query.",
        run_evaluate,
    )
    add_reference(evaluate)
    evaluate.add_argument(
        "--query", required=True, metavar="DIR", help="Folder of query images."
    )
    evaluate.add_argument(
        "--tolerance", type=count(0), required=True, metavar="N",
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
    add_places(evaluate, "; only the paired query images are used")
    add_pattern(evaluate)
    add_training_options(evaluate)
    add_sequence_length(
        evaluate, what=": adds a 'Voting (N) + sequence' row, or applies to the model "
        "of --model (default: the stored length of a sequence model, else none)",
    )
    add_out_dir(evaluate, "skdroso_evaluate_pr.png")
