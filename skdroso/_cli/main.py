"""The ``skdroso`` program: the parser of all commands, and which errors are the user's."""

import argparse
import linecache
import os
import re
import sys
import textwrap

from .._core.blas import one_blas_thread
from .._version import __version__
from .bench import add_bench_parser
from .common import CommandError
from .evaluate import add_demo_parser, add_evaluate_parser
from .options import EPILOG
from .predict import add_predict_parser
from .train import add_train_parser
from .tune import add_tune_parser

# Where a ValueError raised by scikit-learn means invalid input, not a bug: the
# checks of parameters and of data that skdroso's estimators call.
_VALIDATION_MODULES = (
    "sklearn.utils._param_validation",
    "sklearn.utils.validation",
    "sklearn.utils.multiclass",
)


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
        epilog=EPILOG, formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument("--version", action="version", version=f"skdroso {__version__}")
    subparsers = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    for add_parser in (
        add_demo_parser, add_evaluate_parser, add_train_parser, add_predict_parser,
        add_tune_parser, add_bench_parser,
    ):
        add_parser(subparsers)
    return parser


def _raised_by_a_check(exc):
    """Whether ``exc`` comes from a ``raise`` of skdroso or a scikit-learn input check.

    The innermost frame of the traceback tells: a ``raise`` statement in a
    skdroso module is a message written for the user (a missing folder, an
    undecodable image, parameters out of range), and so is an error from
    scikit-learn's parameter and data validation. The same exception type from
    deeper in numpy, OpenCV or any other library, or from a plain bug in
    skdroso, is not, and keeps its traceback. An exception raised in a joblib
    worker process is raised again here by joblib, with the worker's
    traceback as text in its ``__cause__``: the innermost frame of that text
    tells then.
    """
    tb = exc.__traceback__
    if tb is None:
        return False
    while tb.tb_next is not None:
        tb = tb.tb_next
    module = tb.tb_frame.f_globals.get("__name__", "")
    if module == "joblib" or module.startswith("joblib."):
        return _raised_by_a_check_in_a_worker(exc.__cause__)
    line = linecache.getline(tb.tb_frame.f_code.co_filename, tb.tb_lineno)
    return _is_a_check(module, line)


def _is_a_check(module, line):
    """Whether the source ``line`` of ``module`` raises a message written for the user."""
    if module in _VALIDATION_MODULES:
        return True
    if module != "skdroso" and not module.startswith("skdroso."):
        return False
    return line.strip().startswith("raise")


# a frame of a formatted traceback: its file, then its source line
_FRAME = re.compile(r'^  File "(?P<file>[^"]+)", line \d+, in [^\n]*\n(?P<line>[^\n]*)', re.M)


def _raised_by_a_check_in_a_worker(cause):
    """:func:`_raised_by_a_check` of a worker's traceback, kept as text by joblib."""
    frames = _FRAME.findall(str(cause)) if cause is not None else []
    if type(cause).__name__ != "_RemoteTraceback" or not frames:
        return False
    path, line = frames[-1]
    return _is_a_check(_module_of(path), line)


def _module_of(path):
    """The dotted name of the skdroso or scikit-learn module at ``path``, else ``""``.

    The package is the last folder of that name in the path (a checkout in a
    folder called ``skdroso`` may hold scikit-learn in its virtual environment).
    """
    parts = os.path.normpath(os.path.splitext(path)[0]).split(os.sep)
    starts = [i for i, part in enumerate(parts) if part in ("skdroso", "sklearn")]
    if not starts:
        return ""
    dotted = parts[starts[-1]:]
    if not all(part.isidentifier() for part in dotted):
        return ""  # not a module of the package: a folder inside a checkout of it
    return ".".join(dotted[:-1] if dotted[-1] == "__init__" else dotted)


def is_user_error(exc):
    """Whether ``exc`` is a problem with the user's input, reported without a traceback.

    User errors are :class:`CommandError`, the validation errors of skdroso
    and scikit-learn (:class:`ValueError` raised by their checks of parameters
    and data, :class:`~skdroso.exceptions.ModelFileError` included) and
    :class:`OSError` about a path (the operating system's, which name their
    file, or skdroso's own). Anything else is a bug, ours or a library's, and
    is shown with its traceback.

    Parameters
    ----------
    exc : BaseException

    Returns
    -------
    user_error : bool
    """
    if isinstance(exc, CommandError):
        return True
    if isinstance(exc, OSError):
        return exc.filename is not None or _raised_by_a_check(exc)
    if isinstance(exc, ValueError):
        return _raised_by_a_check(exc)
    return False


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
        closed it early, 130 when interrupted. Other exceptions, bugs rather
        than errors in the input, propagate with their traceback (see
        :func:`is_user_error`).
    """
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        # The matrices here are small (192 neurons x places): on a busy 2-core
        # machine, BLAS threads made the demo 7x slower (72 s against 10 s).
        # The core's limit, so that the estimators' own limits nest in it.
        with one_blas_thread():
            return args.func(args)
    except BrokenPipeError:
        # the reader (e.g. ``head``) stopped early: not an error of the input
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 1
    except (CommandError, OSError, ValueError) as exc:
        if not is_user_error(exc):
            raise
        print(f"skdroso: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("skdroso: interrupted", file=sys.stderr)
        return 130
