"""What several commands share: models from the options, progress, model files, folders."""

import sys
from pathlib import Path

from sklearn.frozen import FrozenEstimator
from sklearn.pipeline import Pipeline, make_pipeline

from .. import io as model_io
from .._bench import fly_models
from .._ensemble import VotingDrosoEnsemble
from .._progress import is_terminal
from ..datasets import load_traversal, load_traversal_pair
from ..preprocessing import ImagePreprocessor
from ..sequence import SequenceMatcher


# the recall convention of every PR-AUC and R@100P the commands print (the paper's)
RECALL = "matches"

EVALUATION_COLUMNS = [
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


class CommandError(Exception):
    """A problem with the user's input, reported without a traceback."""


def load_model(path):
    """The model of a file, behind the default preprocessing if it takes rows."""
    if not Path(path).is_file():
        raise CommandError(f"model file not found or not a file: '{path}'.")
    model = model_io.load(path)
    if not isinstance(model, (Pipeline, SequenceMatcher)):
        # a bare classifier takes rows of pixels; the default preprocessing makes them
        model = make_pipeline(ImagePreprocessor(), model)
    return model


def display_name(model):
    """The model's name in the tables: "Voting (64)", "DrosoNet", "... + sequence"."""
    if isinstance(model, SequenceMatcher):
        base = model.estimator_
        return display_name(getattr(base, "estimator", base)) + " + sequence"
    final = model[-1] if isinstance(model, Pipeline) else model
    if isinstance(final, VotingDrosoEnsemble):
        return f"Voting ({final.n_estimators})"
    return type(final).__name__.removesuffix("Classifier")


def stage_messages(args):
    """A function that prints a stage message on stderr, silent with ``--quiet``."""
    if args.quiet:
        return lambda message: None
    return lambda message: print(f"skdroso: {message}", file=sys.stderr, flush=True)


def show_progress(args):
    """Progress of long work: on a terminal by default, always with -v, never with -q."""
    if args.quiet:
        return False
    return args.verbose or is_terminal(sys.stderr)


def set_verbose(model, verbose):
    """Set ``verbose`` on the voting ensembles in ``model`` (pipelines, matchers)."""
    if isinstance(model, VotingDrosoEnsemble):
        model.verbose = verbose
    elif isinstance(model, Pipeline):
        for _, step in model.steps:
            set_verbose(step, verbose)
    else:  # a SequenceMatcher, fitted or not, or a FrozenEstimator
        for name in ("estimator", "estimator_"):
            if getattr(model, name, None) is not None:
                set_verbose(getattr(model, name), verbose)
    return model


def with_progress(model, args):
    """``model`` with the ensemble's progress on when progress is shown."""
    return set_verbose(model, 1) if show_progress(args) else model


def warn(message):
    print(f"skdroso: warning: {message}", file=sys.stderr, flush=True)


def out_path(args, name):
    folder = Path(args.out_dir)
    if folder.exists() and not folder.is_dir():
        raise CommandError(f"--out-dir is not a folder: '{folder}'.")
    folder.mkdir(parents=True, exist_ok=True)
    return folder / name


def preprocessor_for(args):
    return ImagePreprocessor(size=args.size, patch_normalization=args.patch_size)


def command_models(args):
    models = fly_models(
        n_estimators=args.n_estimators, random_state=args.random_state,
        n_jobs=args.n_jobs, vote_range=args.vote_range, preprocessor=preprocessor_for(args),
        sequence_length=getattr(args, "sequence_length", None),
    )
    return {name: with_progress(model, args) for name, model in models.items()}


def with_sequence(model, sequence_length):
    """``model`` placing frames over ``sequence_length`` frames (None: as it is)."""
    if sequence_length is None:
        return model
    if isinstance(model, SequenceMatcher):
        return model.set_params(sequence_length=sequence_length)
    # a fitted model: the matcher reuses it as it is, FrozenEstimator.fit does nothing
    frozen = FrozenEstimator(model)
    return SequenceMatcher(frozen, sequence_length=sequence_length).fit(None, None)


def choose_pairing(args):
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


def read_pair(args):
    """The reference and query folders of ``args``, paired; the pairing and why."""
    pairing, why = choose_pairing(args)
    stage_messages(args)(f"reading '{args.reference}' and '{args.query}' ...")
    data = load_traversal_pair(
        args.reference, args.query, pairing=pairing, places=args.places,
        pattern=args.pattern, tolerance=args.tolerance,
    )
    return data, pairing, why
