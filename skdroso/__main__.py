"""``python -m skdroso``: the command line (see :mod:`skdroso._cli`)."""

import sys

from ._cli import main

sys.exit(main())
