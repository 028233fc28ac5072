"""The one rule for object names, shared by the stages and the Snakemake wildcard.

An object's name becomes a file name (``results/meshes/<name>.ply``), a Snakemake wildcard value,
a word of shell commands and an MLflow run name, so it may hold only letters, digits, ``_``,
``.`` and ``-``, and may not start with ``.`` (a hidden file) or ``-`` (an option). The mesh stage
and the feature stage check every name when they list their objects (while Snakemake builds its
DAG), naming the file or config key it came from; ``workflow/rules/common.smk`` constrains the
``{object}`` wildcard with the same :data:`OBJECT_NAME`.
"""

from __future__ import annotations

import re

from icrcage.errors import UserError

__all__ = ["OBJECT_NAME", "is_object_name", "check_object_name"]

#: regular expression of a valid object name (the Snakemake wildcard constraint)
OBJECT_NAME = r"[A-Za-z0-9_][A-Za-z0-9_.\-]*"
_FULL = re.compile(OBJECT_NAME)
#: longer names would make file names past the usual 255-byte limit with their suffixes
MAX_LENGTH = 200


def is_object_name(name: str) -> bool:
    """Whether ``name`` follows the rule."""
    return isinstance(name, str) and len(name) <= MAX_LENGTH and _FULL.fullmatch(name) is not None


def check_object_name(name: str, where: str) -> str:
    """``name`` if it follows the rule, else ``UserError("<where>: ...")``.

    ``where`` names the input the name came from: a file (``scans/b c.ply``) or a config key.
    """
    if is_object_name(name):
        return name
    if isinstance(name, str) and len(name) > MAX_LENGTH:
        why = f"longer than {MAX_LENGTH} characters"
    else:
        why = ("only letters, digits, '_', '.' and '-', not starting with '.' or '-'; "
               "rename it")
    raise UserError(f"{where}: {name!r} cannot be an object name ({why})")
