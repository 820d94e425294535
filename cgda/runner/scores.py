"""A sweep cell's results against the task's ground truth: what was discarded against what should have been.

Pure functions of names and outcomes: no files, no processes.
"""

from __future__ import annotations

from collections.abc import Iterable


def discard_scores(discarded: Iterable[str], expected: Iterable[str]) -> dict:
    """Precision and recall of a selector's discards against the ones ground truth expects.

    ``precision`` = |discarded & expected| / |discarded| (None when nothing was discarded), ``recall`` =
    |discarded & expected| / |expected| (None when nothing should be), ``right``: the two sets are equal.
    """
    discarded, expected = list(discarded), list(expected)
    hits = len(set(discarded) & set(expected))
    return {
        "discarded": discarded,
        "expected": expected,
        "precision": hits / len(discarded) if discarded else None,
        "recall": hits / len(expected) if expected else None,
        "right": set(discarded) == set(expected),
    }
