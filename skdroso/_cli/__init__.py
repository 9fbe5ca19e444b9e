"""The ``skdroso`` command line: demo, evaluate, train, predict, tune and bench.

Every subcommand measures through :mod:`skdroso._bench` and prints one
markdown table; this package only parses options, reads folders and formats.
One module per command (``evaluate`` holds ``demo`` too), ``options`` and
``common`` for what they share, ``main`` for the program.
Errors a user can act on (a missing folder, an undecodable image, traversals
that cannot be paired) print ``skdroso: error: <message>`` and exit with
status 2, like argparse's own usage errors; any other exception is a bug and
keeps its traceback (:func:`~skdroso._cli.main.is_user_error`).
"""

from .common import CommandError
from .main import build_parser, is_user_error, main
from .options import EPILOG as _EPILOG  # noqa: F401  (tests read the epilog)
from .options import parse_places, parse_size, parse_vote_range

__all__ = [
    "CommandError",
    "build_parser",
    "is_user_error",
    "main",
    "parse_places",
    "parse_size",
    "parse_vote_range",
]
