"""Command-line parsing that keeps pyco's promise for bad input: one line, exit status 2.

argparse answers a bad option with its usage block and then the error (several lines, the error
last, where a wrapped usage can push it off a small terminal), and takes any unambiguous prefix of
an option for the option (``--gen 5`` runs ``--generations 5``, and a typo such as ``--seed`` for
``--seeds`` may silently be another option). :class:`Parser` prints only
``prog: error: <what> (see prog --help)`` and takes options only as spelled in full.

    >>> p = Parser(prog="demo")
    >>> _ = p.add_argument("--generations", type=int)
    >>> p.parse_args(["--generations", "3"]).generations
    3
"""

from __future__ import annotations

import argparse
from typing import NoReturn

__all__ = ["Parser"]


class Parser(argparse.ArgumentParser):
    """An :class:`argparse.ArgumentParser` whose refusals are one line and whose options are exact.

    Takes argparse's arguments; ``allow_abbrev`` defaults to False here. Sub-command parsers made
    with ``add_subparsers().add_parser`` are of this class too (argparse uses the parent's class).
    """

    def __init__(self, *args, allow_abbrev: bool = False, **kwargs) -> None:
        super().__init__(*args, allow_abbrev=allow_abbrev, **kwargs)

    def error(self, message: str) -> NoReturn:
        """Print ``prog: error: message (see prog --help)`` on stderr, on one line, and exit 2.

        ``message``: argparse's description of what is wrong (or the caller's, via ``parser.error``).
        """
        one_line = " ".join(str(message).split())
        self.exit(2, f"{self.prog}: error: {one_line} (see {self.prog} --help)\n")
