"""Which 2D objects the cage stage takes, and where each one's polygon comes from.

The stage scores the grasps of every object of the feature table (:mod:`icrcage.grasp2d.stage`):
the known polygons (``features.known``: ``config/objects2d/<name>.yaml``, a user's own polygon
files included) and the silhouettes (``features.silhouettes``: image folders, scikit-image's
bundled images). A silhouette's polygon is rebuilt here from its image with the feature stage's
own function (:func:`icrcage.grasp2d.silhouettes.silhouette_object`, the same section), so its
contacts are the feature table's 100 points; the feature stage's ``<object>.json`` files cannot
be the input, since that stage reads the cage tables (f_pc) and so runs after this one.

Everything here but :func:`load_object` is cheap (no image is read): the Snakefile calls it.
"""

from __future__ import annotations

from icrcage.errors import UserError


def object_sources(features: dict | None) -> dict[str, str]:
    """Every object of the feature table, in its order: name -> where its polygon comes from
    (the known object's YAML file, the silhouette's image file, or ``skimage.data.<name>``)."""
    from icrcage.grasp2d.objects import objects_dir
    from icrcage.grasp2d.silhouettes import silhouette_sources
    from icrcage.grasp2d.settings import merged, object_names

    f = merged(features)
    object_names(f)  # names unique across known objects and silhouettes (UserError otherwise)
    out = {str(n): str(objects_dir() / f"{n}.yaml") for n in f["known"] or []}
    out.update({name: src for name, src, _ in silhouette_sources(f["silhouettes"])})
    return out


def check_objects(names: list[str], features: dict | None) -> None:
    """UserError (one line) naming every one of ``names`` that the feature table does not hold."""
    sources = object_sources(features)
    missing = [n for n in names if n not in sources]
    if missing:
        raise UserError(f"cage.objects: {', '.join(missing)} not among the known 2D objects or "
                        f"silhouettes of the feature table ({', '.join(sources) or 'none'})")


def require_object(name: str, features: dict | None) -> None:
    """UserError (one line) when the feature table has no object called ``name`` (a known object
    is found without listing the silhouettes' folders)."""
    from icrcage.grasp2d.settings import merged

    if name in (merged(features)["known"] or []):
        return
    sources = object_sources(features)
    if name not in sources:
        raise UserError(f"cage: {name}: not a known 2D object nor a silhouette of the feature "
                        f"table (the stage takes: {', '.join(sources) or 'none'})")


def is_silhouette(name: str, features: dict | None) -> bool:
    """Whether ``name`` is one of the feature table's silhouettes (not a known polygon)."""
    from icrcage.grasp2d.settings import merged

    return name not in (merged(features)["known"] or []) and name in object_sources(features)


def input_files(name: str, features: dict | None) -> list[str]:
    """The file a cage job of ``name`` reads: its YAML or its image (none for scikit-image's
    bundled silhouettes, which are package data)."""
    src = object_sources(features).get(name)
    return [] if src is None or src.startswith("skimage.data.") else [src]


def load_object(name: str, features: dict | None):
    """The :class:`~icrcage.grasp2d.objects.Object2D` called ``name``, as the feature stage builds
    it. UserError (one line) when the feature table has no such object."""
    from icrcage.grasp2d.objects import load_known
    from icrcage.grasp2d.silhouettes import silhouette_object, silhouette_sources
    from icrcage.grasp2d.settings import merged

    f = merged(features)
    if name in (f["known"] or []):
        return load_known([name])[0]
    require_object(name, f)
    loader, src = next((load, src) for sname, src, load in silhouette_sources(f["silhouettes"])
                       if sname == name)
    return silhouette_object(name, loader(), f["silhouettes"], src)


def job_overrides(section: dict, features: dict | None, name: str) -> list[str]:
    """The command line of the cage job of ``name`` (Hydra overrides): the cage section but its
    object list, the contacts it shares with the feature table, and where the object comes from:
    a known object alone (``features.known=[name]``, no silhouettes), or a silhouette with the
    ``features.silhouettes`` section that builds its polygon (no known objects). Only what the
    job depends on, so that Snakemake reruns the jobs a change concerns."""
    from icrcage import config as icfg
    from icrcage.grasp2d.settings import merged

    f = merged(features)
    out = icfg.to_overrides("cage", {k: v for k, v in section.items() if k != "objects"})
    out += icfg.to_overrides("features.contacts", f["contacts"])
    return out + source_overrides(name, f)


def source_overrides(name: str, features: dict) -> list[str]:
    """Where one object's job finds its polygon, as Hydra overrides of the (merged) features
    section: a known object alone (``features.known=[name]``, no silhouettes), or a silhouette
    with the ``features.silhouettes`` section that builds its polygon (no known objects)."""
    from icrcage import config as icfg

    if is_silhouette(name, features):
        return (icfg.to_overrides("features", {"known": []})
                + icfg.to_overrides("features.silhouettes", features["silhouettes"]))
    return (icfg.to_overrides("features", {"known": [name]})
            + icfg.to_overrides("features.silhouettes", {"skimage": [], "folders": []}))
