"""Options shared by the commands: argparse types, option builders, the epilog."""

import argparse
import textwrap


# the defaults of the options that only shape the models a command trains
# (evaluate ignores them with --model, and says so)
TRAINING_DEFAULTS = {
    "n_estimators": 64, "vote_range": 0.5, "size": (64, 32), "patch_size": 8,
    "random_state": 0, "n_jobs": None,
}

EPILOG = """\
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


def count(minimum):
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


def job_count(text):
    value = count(-(2**31))(text)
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


def patch_size(text):
    if text.strip().lower() in ("none", "0"):
        return None
    return count(2)(text)


def list_of(parse):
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


def add_model_options(
    parser, *, n_estimators=TRAINING_DEFAULTS["n_estimators"],
    n_estimators_help="default 64, as in the paper",
    random_state_help="Seed of every model (default 0).",
):
    parser.add_argument(
        "--n-estimators", type=count(1), default=n_estimators, metavar="N",
        help=f"Members of the voting ensemble ({n_estimators_help}).",
    )
    parser.add_argument(
        "--random-state", type=int, default=TRAINING_DEFAULTS["random_state"],
        metavar="SEED", help=random_state_help
    )
    parser.add_argument(
        "--n-jobs", type=job_count, default=None, metavar="N",
        help="Parallel jobs for the ensemble's fit (joblib; -1 = all cores; "
        "default 1). At most one per member; a small map is fitted in one thread "
        "whatever N, where workers would cost more to start than the work.",
    )


def add_vote_range(parser):
    parser.add_argument(
        "--vote-range", type=parse_vote_range, default=TRAINING_DEFAULTS["vote_range"],
        metavar="R",
        help="Vote range of the ensemble: a number of places (an integer, 0 = "
        "each member votes for its best place only), a fraction of the places in "
        "(0, 1] (default 0.5, the paper's), or 'none' (an unbounded soft vote).",
    )


def add_preprocessing_options(parser):
    parser.add_argument(
        "--size", type=parse_size, default=TRAINING_DEFAULTS["size"], metavar="WxH",
        help="Size the images are resized to, in pixels (default 64x32 = 2048 "
        "pixels, the paper's).",
    )
    parser.add_argument(
        "--patch-size", type=patch_size, default=TRAINING_DEFAULTS["patch_size"],
        metavar="P",
        help="Patch normalisation: each P x P patch of the resized image gets "
        "zero mean and unit variance (default 8; 'none' turns it off).",
    )


def add_training_options(parser, **model_options):
    """The options of the models a command trains: members, seed, jobs, vote, images.

    ``model_options`` go to :func:`add_model_options`.
    """
    add_model_options(parser, **model_options)
    add_vote_range(parser)
    add_preprocessing_options(parser)


def add_pattern(parser):
    parser.add_argument(
        "--pattern", metavar="GLOB",
        help="Take only the files whose names match GLOB (case-sensitive), e.g. "
        "'*.png'; default: every file with an image extension.",
    )


def add_places(parser, what):
    parser.add_argument(
        "--places", type=parse_places, metavar="START:STOP",
        help="Reference places to use, by position in route order, e.g. 1000:2000 "
        f"(either end may be left out){what}. Default: all.",
    )


def add_sequence_length(parser, default=None, what=""):
    parser.add_argument(
        "--sequence-length", type=count(1), default=default, metavar="L",
        help="Place each frame by the best line through the scores of the last L "
        "frames, the images in route order (skdroso.sequence.SequenceMatcher; 1 is "
        f"the model alone){what}.",
    )


def add_reference(parser, required=True):
    parser.add_argument(
        "--reference", required=required, metavar="DIR",
        help="Folder of reference images, one per place, in route order (natural "
        "sort of the file names: img2 before img10).",
    )


def add_common(parser):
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


def add_out_dir(parser, figure):
    parser.add_argument(
        "--out-dir", default=".", metavar="DIR",
        help=f"Folder for the PR figure '{figure}' (created if missing; default: "
        "the current folder). The figure needs matplotlib; without it, only the "
        "table is printed.",
    )


def subparser(subparsers, name, summary, description, func):
    parser = subparsers.add_parser(
        name, help=summary, description=textwrap.fill(description, 79), epilog=EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.set_defaults(func=func)
    add_common(parser)
    return parser
