"""The command line's argument parser: defaults shown in every help line, and "did you mean".

argparse's ``suggest_on_error`` arrives in Python 3.14; this gives the same
to every Python the package supports, for misspelt options as well as
choices: ``t2biped run --seeds 3`` answers "did you mean --seed?".
"""

from __future__ import annotations

import argparse
import difflib
import re
from typing import Any, NoReturn, Sequence

__all__ = ["Parser", "HelpFormatter", "suggestions"]


class HelpFormatter(argparse.RawDescriptionHelpFormatter):
    """Appends "(default: X)" to an option's help where the text does not give it."""

    def _get_help_string(self, action: argparse.Action) -> str:
        text = action.help or ""
        if (action.option_strings and "default" not in text and "%(default)" not in text
                and action.default not in (None, False, argparse.SUPPRESS)):
            text += " (default: %(default)s)"
        return text


def suggestions(word: str, candidates: Sequence[str], n: int = 2) -> list[str]:
    """The closest candidates to a mistyped word (difflib's ratio >= 0.6), best first."""
    return difflib.get_close_matches(word, list(candidates), n=n, cutoff=0.6)


class Parser(argparse.ArgumentParser):
    """An ArgumentParser whose usage errors suggest the nearest option of the command used."""

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        kwargs.setdefault("formatter_class", HelpFormatter)
        super().__init__(*args, **kwargs)
        self._argv: list[str] = []

    def parse_known_args(self, args: Sequence[str] | None = None, namespace: Any = None) -> Any:
        if args is not None:
            self._argv = list(args)
        return super().parse_known_args(args, namespace)

    def _options_of_command(self) -> list[str]:
        """Option strings of this parser and of the subcommand named in the arguments."""
        options = list(self._option_string_actions)
        for action in self._actions:
            if isinstance(action, argparse._SubParsersAction):
                for word in self._argv:
                    if word in action.choices:
                        options += list(action.choices[word]._option_string_actions)
                        break
        return options

    def error(self, message: str) -> NoReturn:
        unknown = re.search(r"unrecognized arguments: (.*)", message)
        hints = []
        if unknown:
            for word in unknown.group(1).split():
                if word.startswith("-"):
                    close = suggestions(word.split("=")[0], self._options_of_command())
                    if close:
                        hints.append(f"{word}: did you mean {' or '.join(close)}?")
        choice = re.search(r"invalid choice: '([^']*)' \(choose from (.*)\)", message)
        if choice:
            options = re.findall(r"'([^']*)'", choice.group(2)) or [c.strip() for c in choice.group(2).split(",")]
            close = suggestions(choice.group(1), options)
            if close:
                hints.append(f"did you mean {' or '.join(close)}?")
        super().error(message + ("; " + "; ".join(hints) if hints else ""))
