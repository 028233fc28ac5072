"""The pipeline's schemas, one per section of the config tree, and the tree they validate.

Each schema lives in its stage's package (the stage knows its keys); this module only lists them,
so :mod:`icrcage.config` stays a composer that depends on no stage. :func:`compose` is what the
Snakefile, every stage CLI and the Python API call: the tree of ``config/`` with the overrides,
validated section by section before any work starts.
"""

from __future__ import annotations

import os
from collections.abc import Iterable

from icrcage import config
from icrcage.cage.settings import CageSettings
from icrcage.grasp2d.settings import FeaturesSettings
from icrcage.icr.settings import IcrSettings
from icrcage.learn.settings import LearnSettings
from icrcage.mesh.settings import MeshSettings
from icrcage.physics.settings import PhysicsSettings
from icrcage.report.settings import ReportSettings
from icrcage.survey.settings import SurveySettings
from icrcage.tracking_settings import TrackingSettings

#: section of the tree -> its schema (an :class:`icrcage.schema.Section` subclass)
SCHEMAS: dict[str, type] = {
    "mesh": MeshSettings,
    "icr": IcrSettings,
    "report": ReportSettings,
    "tracking": TrackingSettings,
    "survey": SurveySettings,
    "features": FeaturesSettings,
    "cage": CageSettings,
    "physics": PhysicsSettings,
    "learn": LearnSettings,
}


def compose(overrides: Iterable[str] = (), config_dir: str | os.PathLike | None = None) -> dict:
    """The tree composed by :func:`icrcage.config.compose` with ``overrides``, every section
    checked by its schema; the survey's rater files expanded (a folder's content may have changed
    since the tree was cached)."""
    from icrcage.survey.settings import with_rater_files

    return with_rater_files(config.compose(overrides, config_dir, schemas=SCHEMAS))
