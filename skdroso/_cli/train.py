"""``skdroso train``: fit a model on a reference folder and save it, or grow a saved one."""

import time
from pathlib import Path

from sklearn.pipeline import Pipeline

from .._utils.files import check_model_destination
from ..datasets import load_traversal
from ..preprocessing import ImagePreprocessor
from ..sequence import SequenceMatcher
from .common import (
    CommandError,
    command_models,
    display_name,
    model_io,
    stage_messages,
)
from .options import (
    add_pattern,
    add_places,
    add_reference,
    add_sequence_length,
    add_training_options,
    subparser,
)


_MODEL_CHOICES = ("flynet", "drosonet", "ensemble")  # the order of fly_models


def _reference_places(args):
    """Images of the chosen reference places and their labels: positions in route order.

    The folder is listed once; the chosen images are read (and decoded once)
    by the model's preprocessing, from their paths.
    """
    paths, names = load_traversal(args.reference, pattern=args.pattern, return_paths=True)
    positions = range(len(paths))[args.places or slice(None)]
    if len(positions) == 0:
        raise CommandError(
            f"--places {args.places.start}:{args.places.stop} selects none of the "
            f"{len(paths)} images of '{args.reference}'."
        )
    return [paths[i] for i in positions], [names[i] for i in positions], list(positions)


def run_train(args):
    if args.add_reference is not None:
        return _run_grow(args)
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
    check_model_destination(args.out)  # a typo in --out costs no training
    images, names, places = _reference_places(args)
    name, model = list(command_models(args).items())[_MODEL_CHOICES.index(kind)]
    if args.sequence_length is not None:
        model = SequenceMatcher(model, sequence_length=args.sequence_length)
        name = f"{name} + sequence ({args.sequence_length} frames)"
    stage_messages(args)(f"fitting {name} on {len(images)} places from '{args.reference}' ...")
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


def _run_grow(args):
    """``train --model FILE --add-reference DIR``: append the folder's images as new places."""
    if args.model is None or args.reference is not None:
        raise CommandError(
            "--add-reference grows a saved model: give it with --model FILE (the model"
            " to grow) and without --reference (which fits a new model)."
        )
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
    check_model_destination(out)  # a typo in --out costs no training
    images, names = load_traversal(args.add_reference, pattern=args.pattern)
    first = int(places[-1]) + 1
    labels = list(range(first, first + len(images)))
    if isinstance(model, Pipeline):
        X = model[:-1].transform(images)
    else:  # a bare classifier takes the rows of the default preprocessing
        X = ImagePreprocessor().fit_transform(images)
    name = display_name(model)
    stage_messages(args)(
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


def add_train_parser(subparsers):
    """The ``train`` command's parser."""
    train = subparser(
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
        run_train,
    )
    add_reference(train, required=False)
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
    add_places(train, "; the labels stay their positions in the whole route")
    add_pattern(train)
    add_training_options(train)
    add_sequence_length(
        train, what=": the saved model is a SequenceMatcher of that length, which "
        "'predict' and 'evaluate --model' use (default: none)",
    )
