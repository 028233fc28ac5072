"""The ``tracking`` section of the config (``config/tracking/default.yaml``): its schema.

Kept apart from :mod:`icrcage.tracking` (MLflow runs) so that checking a tree stays cheap.
"""

from __future__ import annotations

from typing import Annotated

from pydantic import Field

from icrcage.schema import Section

NonEmpty = Annotated[str, Field(min_length=1)]


class TrackingSettings(Section):
    """``tracking``: whether runs are logged, the store's URI, new experiments' artifact root,
    the experiment of stand-alone stage runs."""

    enabled: bool
    uri: NonEmpty
    artifacts: NonEmpty
    experiment: NonEmpty
