"""The console script ``t2biped``: the first import of the CLI, interruptible.

``t2biped.cli`` loads argparse, the option types and, through them, part
of numpy: about a second on a cold start. A Ctrl-C in that second used to
end in a KeyboardInterrupt traceback from the import machinery, before
:func:`t2biped.cli.main` could install its handler. This module imports
nothing but :mod:`sys` at its top, does the import inside a handler, and
reports an interrupt there as :func:`~t2biped.cli.main` does: one line on
stderr, exit status 130.
"""

from __future__ import annotations

import sys

# Imports inside functions are lazy on purpose: the command line starts without Pinocchio, SciPy or matplotlib
# (`t2biped --help` loads numpy alone); each command loads what it runs.

__all__ = ["main", "EXIT_INTERRUPTED"]

#: Exit status after SIGINT (128 + 2), as t2biped.cli.
EXIT_INTERRUPTED = 130


def main() -> int:
    """Import the CLI and run it on ``sys.argv[1:]``; return the exit status."""
    try:
        from .cli import main as cli_main
    except KeyboardInterrupt:
        print("t2biped: interrupted by SIGINT", file=sys.stderr)
        return EXIT_INTERRUPTED
    return cli_main()
