"""argparse actions shared by every command's parser (the cli layer's, used by the
runtime's and the view's sub-commands too)."""

from __future__ import annotations

import argparse

#: the namespace attribute that holds the notices of the old spellings parsed
NOTICES = "_notices"


class DeprecatedOption(argparse.Action):
    """An option's old spelling: accepted, with a one-line notice naming the new one, and
    hidden from ``--help``. ``append``: the new option is repeatable.

    The notice is queued on the namespace (:func:`pop_notices`), not printed: it is
    parsed before ``--quiet`` is known, and ``--quiet`` silences it."""

    def __init__(self, option_strings, dest, instead: str, append: bool = False, **kwargs):
        super().__init__(option_strings, dest, help=argparse.SUPPRESS, **kwargs)
        self.instead, self.append = instead, append

    def __call__(self, parser, namespace, values, option_string=None):
        namespace.__dict__.setdefault(NOTICES, []).append(
            f"hapticlab: note: {option_string} is deprecated; use {self.instead} (same "
            "meaning)")
        if self.append:
            values = [*(getattr(namespace, self.dest, None) or []), values]
        elif getattr(namespace, self.dest, None) is not None:
            parser.error(self.twice(option_string))
        else:  # the new spelling given after it would overwrite it: main() checks
            namespace.__dict__.setdefault("_aliased", []).append(
                (self.dest, values, self.twice(option_string)))
        setattr(namespace, self.dest, values)

    def twice(self, option_string: str) -> str:
        return f"{option_string} is the old spelling of {self.instead}: give {self.instead} once"


def pop_notices(namespace: argparse.Namespace) -> list[str]:
    """The old spellings' notices queued while ``namespace`` was parsed, removed from it
    (the command line prints them unless ``--quiet``)."""
    return vars(namespace).pop(NOTICES, [])
