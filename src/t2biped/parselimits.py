"""Limits on hostile text before a parser sees it: nesting depth.

The standard library's JSON and TOML parsers recurse once per nested
array or table, so a file of 100,000 ``[`` ends in a RecursionError (or,
at worse, a crash of the interpreter) instead of a parse error. Every
reader of a user-supplied JSON or TOML document (presets, run-file
headers, checkpoints) measures its nesting with :func:`nesting_depth`,
which is linear and does not recurse, and refuses the document above its
limit with a message naming the file.
"""

from __future__ import annotations

__all__ = ["nesting_depth"]


def nesting_depth(text: str) -> int:
    """Deepest nesting of ``[``/``{`` in TOML or JSON ``text``, outside
    strings and ``#`` comments (an upper bound for TOML, where ``[[x]]``
    headers count 2). Linear time, no recursion."""
    depth = deepest = 0
    quote: str | None = None
    i, n = 0, len(text)
    while i < n:
        c = text[i]
        if quote is not None:
            if c == "\\" and quote[0] == '"':
                i += 2
                continue
            if text.startswith(quote, i):
                i += len(quote)
                quote = None
                continue
        elif c in "\"'":
            quote = text[i:i + 3] if text.startswith(c * 3, i) else c
            i += len(quote)
            continue
        elif c == "#":
            j = text.find("\n", i)
            i = n if j < 0 else j
            continue
        elif c in "[{":
            depth += 1
            deepest = max(deepest, depth)
        elif c in "]}":
            depth = max(0, depth - 1)
        i += 1
    return deepest
