"""One ICR level's record and log line, shared by every back-end (:mod:`.engine`, :mod:`.cuda`).

A level record is the plain dict that goes into ``ICRResult.levels`` and summary.json:
``{"h": int, "pairs": int, "best": {"i", "j", "n1", "n2", "q"}}`` with ``q = key / 3`` (``key`` is
the exact integer 3Q of the level's best pair). Kept apart from the engine so that the CUDA module
need not import the engine that dispatches to it.
"""

from __future__ import annotations

import logging

from ..progress import duration

log = logging.getLogger("icrcage.icr")


def level_record(h, count, key, i, j, n1, n2) -> dict:
    """The record of level ``h``: ``count`` ICR pairs, the best pair (i, j) of ball sizes n1, n2."""
    return {"h": int(h), "pairs": int(count),
            "best": {"i": int(i), "j": int(j), "n1": int(n1), "n2": int(n2), "q": key / 3.0}}


def log_level(h, count, key, elapsed_s: float | None = None) -> None:
    """One INFO line per level on the ``icrcage.icr`` logger, with the run's seconds so far.

    The number of levels is not known in advance (a level without ICR ends the run), so the
    line gives the time spent, not an ETA.
    """
    took = "" if elapsed_s is None else f" ({duration(elapsed_s)} since the start)"
    log.info("level h=%d: %d ICR pairs, best Q %.2f%s", h, count, key / 3.0, took)
