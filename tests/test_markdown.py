"""icrcage.markdown: the one pipe-table writer (pandas' to_markdown) of every stage's tables."""

import re

import pandas as pd
import pytest

from icrcage.markdown import document, pipe_table


def _rows(text: str) -> list[list[str]]:
    return [[c.strip() for c in line.strip().strip("|").split("|")]
            for line in text.splitlines()]


def test_cells_are_shown_as_given_with_the_alignment_asked():
    frame = pd.DataFrame({"object": ["banana", "cup"], "q": ["0.1000", "12"], "n": [3, 40]})
    text = pipe_table(frame, ["left", "right", "right"])
    header, separator, *body = _rows(text)
    assert header == ["object", "q", "n"]
    assert body == [["banana", "0.1000", "3"], ["cup", "12", "40"]]  # "0.1000" not re-parsed
    assert [bool(re.fullmatch(r":-+", c)) for c in separator] == [True, False, False]
    assert all(re.fullmatch(r"-+:", c) for c in separator[1:])
    assert not text.endswith("\n")
    # the default is left-aligned columns
    assert all(re.fullmatch(r":-+", c) for c in _rows(pipe_table(frame))[1])


def test_empty_frame_gives_the_header_only():
    header, separator = _rows(pipe_table(pd.DataFrame(columns=["a", "b"])))
    assert header == ["a", "b"] and all(re.fullmatch(r"-+", c) for c in separator)


def test_wrong_alignment_count_is_refused():
    with pytest.raises(ValueError, match="2 entries for 3 columns"):
        pipe_table(pd.DataFrame({"a": [1], "b": [2], "c": [3]}), ["left", "right"])


def test_document_joins_parts_with_blank_lines():
    assert document("T", "| a |", "- note") == "# T\n\n| a |\n\n- note\n"
