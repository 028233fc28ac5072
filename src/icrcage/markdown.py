"""The one Markdown table writer of every stage: GitHub pipe tables through pandas' ``to_markdown``.

Callers format their cells (the digits a table prints are the table's business); this module
only lays them out, so a cell's text is shown exactly as given (no re-parsing of numbers).
"""

from __future__ import annotations

from collections.abc import Sequence

import pandas as pd


def pipe_table(frame: pd.DataFrame, align: Sequence[str] | None = None) -> str:
    """``frame`` as a GitHub pipe table (header, separator, one line per row; no final newline).

    Parameters
    ----------
    frame : DataFrame
      Its column names are the header; every cell is shown as ``str(cell)``.
    align : sequence of {"left", "right", "center"}, optional
      One per column (default: left).
    """
    shown = frame.astype(str) if len(frame.columns) else frame.copy()
    shown.columns = [str(c) for c in shown.columns]
    colalign = list(align) if align is not None else ["left"] * len(shown.columns)
    if len(colalign) != len(shown.columns):
        raise ValueError(f"align: {len(colalign)} entries for {len(shown.columns)} columns")
    return shown.to_markdown(index=False, disable_numparse=True, colalign=colalign)


def document(title: str, *parts: str) -> str:
    """``# title``, then each part (a table, a paragraph, a list) separated by a blank line."""
    return "\n\n".join([f"# {title}", *parts]) + "\n"
