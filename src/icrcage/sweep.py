"""Config sweeps: a grid of configurations run as one Snakemake DAG, shared stages computed once.

``snakemake --config overrides="experiment=quick" sweep="features.theta_deg=10,20 learn.folds=3,5"``
reads the sweep with Hydra's own override grammar (``a=1,2``, ``range(…)``, ``choice(…)``) and
makes a grid of points (here 4), each one composed config (the base overrides, then the point's
values). :func:`plan` composes and validates every point before any job starts and gives each
stage of each point an output folder named by a short hash of the config the stage depends on
(:data:`STAGES`): ``results/sweeps/stages/<stage>-<hash>/``, laid out as a plain run's
``results/``. Points that agree on everything a stage reads get the same folder, so Snakemake sees
the same files and runs the stage once: a sweep over a learning key reuses the meshes, ICR,
cages and features of the other points. workflow/rules/sweep.smk loads the workflow once per
point as a Snakemake module, its paths mapped to these folders; ``icrcage sweep summary`` then
lines the points up (``results/sweeps/<name>/summary.{csv,md}`` and one figure per headline
figure, see :mod:`icrcage.sweep_summary`). A plain run (no sweep) never comes here. See
docs/sweeps.md.
"""

from __future__ import annotations

import difflib
import hashlib
import itertools
import json
import re
import shlex
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from icrcage import config as icfg
from icrcage.errors import UserError
from icrcage.schemas import compose as compose_tree
# where the stage folders of every sweep live (shared between sweeps, too)
from icrcage.sweep_runs import STAGES_DIR

#: The folder of one sweep: its points' links, summary and figures.
SWEEPS_DIR = "results/sweeps"


@dataclass(frozen=True)
class Stage:
    """What one stage reads and where it writes.

    keys : config keys (sections or dotted keys) whose values the stage's outputs depend on.
    ignore : keys under ``keys`` that only choose which jobs run (an object list), not what a
      file holds; left out of the hash.
    after : upstream stages (their hashes enter this one's: a changed mesh changes the ICR).
    folders : what the stage writes: ``"meshes"`` is a folder ``results/meshes/`` its rules name
      directly; ``"@features.out_dir"`` a config key naming a folder (default under ``results/``);
      ``"@physics.figures_dir/fig_dp_"`` the files starting ``fig_dp_`` in the folder of a key
      that another stage owns (their rule must take its folder from its output paths).
    """

    keys: tuple[str, ...]
    after: tuple[str, ...]
    folders: tuple[str, ...]
    ignore: tuple[str, ...] = ()


#: Every stage of the DAG: what it depends on, where it writes. A new stage joins with one line.
STAGES: dict[str, Stage] = {
    "mesh": Stage(("mesh",), (), ("meshes", "logs/mesh"), ignore=("mesh.out_dir",)),
    "icr": Stage(("icr",), ("mesh",), ("icr", "logs/icr"),
                 ignore=("icr.thetas", "icr.objects", "icr.figure_theta", "icr.out_dir")),
    "report": Stage(("report", "icr.thetas", "icr.objects", "icr.figure_theta"), ("icr",),
                    ("tables", "figures", "logs/report"),
                    ignore=("report.tables_dir", "report.figures_dir")),
    "cage": Stage(("cage", "features.contacts", "features.silhouettes"), (),
                  ("@cage.out_dir", "@cage.figures_dir", "logs/cage"), ignore=("cage.objects",)),
    # the simulations read an object's polygon (a known object's file, a silhouette's section),
    # its contacts and the friction angle (icrcage.physics.settings.job_overrides), no cage
    "physics": Stage(("physics", "features.contacts", "features.theta_deg",
                      "features.silhouettes"), (),
                     ("@physics.out_dir", "@physics.figures_dir", "logs/physics"),
                     ignore=("physics.objects", "physics.correlations")),
    # features.cage_dir: the workflow names the cage stage's folder (its hash says what it holds)
    "features": Stage(("features",), ("cage", "physics"),
                      ("@features.out_dir", "@features.objects_dir", "@features.figures_dir",
                       "logs/features"), ignore=("features.cage_dir",)),
    # physics_correlations reads the feature table: its own folders, so that a features key
    # reruns the correlations per point and the simulations once; its figures share
    # physics.figures_dir with the simulations' (the fig_dp_ files move)
    "physics_correlations": Stage(("physics.correlations", "physics.figures"), ("features",),
                                  ("@physics.tables_dir", "@physics.figures_dir/fig_dp_",
                                   "logs/physics_correlations")),
    "learn": Stage(("learn", "features.labels"), ("features",),
                   ("@learn.out_dir", "@learn.tables_dir", "@learn.figures_dir", "logs/learn")),
    "survey": Stage(("survey", "features.theta_deg"), ("learn",),
                    ("@survey.out_dir", "@survey.tables_dir", "@survey.figures_dir", "logs/survey")),
    # the paper's index reads every stage's files: each point has its own
    "paper": Stage((), ("report", "cage", "physics", "features", "physics_correlations", "learn",
                        "survey"), ("@report.paper_dir", "logs/paper")),
}

_NAME = re.compile(r"^[A-Za-z0-9_.+\-]+$")
_UNSAFE = re.compile(r"[^A-Za-z0-9_.+\-\[\]]")


# --------------------------------------------------------------------------------------------
# The sweep: axes from Hydra's override grammar, points of the grid


@dataclass(frozen=True)
class Axis:
    """One swept key and its values, as override strings (``"10"``, ``"RRT"``, ``"[1,2]"``)."""

    key: str
    values: tuple[str, ...]
    parsed: tuple[Any, ...]


@dataclass
class Point:
    """One configuration of the grid.

    name : ``"theta_deg=10,planner=RRT"`` (Hydra's override_dirname style), its folder name.
    values : swept key -> value (override string).
    overrides : the base overrides, then the point's ``key=value``.
    cfg : the composed tree (without the stage folders).
    hashes : stage -> short hash of what it depends on; folders : stage -> its folder.
    """

    name: str
    values: dict[str, str]
    overrides: list[str]
    cfg: dict = field(repr=False)
    hashes: dict[str, str] = field(default_factory=dict)
    folders: dict[str, str] = field(default_factory=dict)

    @property
    def module(self) -> str:
        """A Python identifier for the point's Snakemake module (its rules: ``<module>_<rule>``)."""
        return "sweep_" + re.sub(r"\W", "_", self.name)

    def dir_overrides(self) -> list[str]:
        """``++features.out_dir=results/sweeps/stages/features-<hash>/features`` ... : the
        folders the stage CLIs write to, moved into the point's stage folders."""
        out = []
        for stage, spec in STAGES.items():
            for folder in spec.folders:
                key = folder[1:]
                if (folder.startswith("@") and "/" not in key
                        and icfg.value_at(self.cfg, key, None) is not None):
                    plain = _relative_to_results(icfg.value_at(self.cfg, key), key)
                    out.append(f"++{key}={self.folders[stage]}/{plain}")
        return out

    def replace_prefix(self) -> dict[str, str]:
        """The folders the rules name directly (``results/meshes/``), mapped to the point's
        stage folders, and the files of a stage in a folder another stage owns
        (``.../physics-<hash>/figures/fig_dp_`` -> ``.../physics_correlations-<hash>/...``):
        Snakemake's ``replace_prefix`` of the point's module."""
        out = {}
        for stage, spec in STAGES.items():
            for folder in spec.folders:
                if not folder.startswith("@"):
                    out[f"results/{folder}/"] = f"{self.folders[stage]}/{folder}/"
                elif "/" in folder:
                    key, files = folder[1:].split("/", 1)
                    if icfg.value_at(self.cfg, key, None) is None:
                        continue
                    plain = _relative_to_results(icfg.value_at(self.cfg, key), key)
                    out[f"{self.folders[_owner(key)]}/{plain}/{files}"] = (
                        f"{self.folders[stage]}/{plain}/{files}")
        return out

    def module_overrides(self) -> list[str]:
        """What the point's module composes: its overrides and the stage folders."""
        return [*self.overrides, *self.dir_overrides()]

    def path(self, stage: str, relative: str) -> str:
        """The file a plain run writes to ``results/<relative>``, written by ``stage``, in this
        point's folders."""
        return f"{self.folders[stage]}/{relative}"


@dataclass
class Sweep:
    name: str
    axes: list[Axis]
    points: list[Point]
    base: list[str]

    @property
    def dir(self) -> str:
        return f"{SWEEPS_DIR}/{self.name}"

    def point_dir(self, point: Point) -> str:
        return f"{self.dir}/{point.name}"


def parse_sweep(text: str) -> list[Axis]:
    """Read ``"a.b=1,2 c=range(3) d=choice(x,y)"`` with Hydra's override parser.

    Raises UserError (one line) for a malformed sweep, a key swept twice, an empty value list, a
    value listed twice, and sweeps that do not give a fixed list (``interval``, ``glob``,
    ``shuffle``) or that add or delete keys (``+a=``, ``~a``).
    """
    from hydra.core.override_parser.overrides_parser import OverridesParser
    from hydra.errors import HydraException

    items = icfg.split_overrides(text)
    if not items:
        raise UserError("sweep: no key=values given")
    parser = OverridesParser.create()
    axes: list[Axis] = []
    for item in items:
        if "(" in item and item.split("=", 1)[-1].strip().startswith(("glob(", "shuffle(")):
            raise UserError(f"sweep: {item}: glob and shuffle are not supported "
                            "(a sweep is a fixed, ordered list of values)")
        try:
            override = parser.parse_overrides([item])[0]
        except HydraException as exc:
            raise UserError(f"sweep: {item}: {icfg._one_line(exc)}") from None
        key = override.key_or_group
        if override.is_add() or override.is_force_add() or override.is_delete():
            raise UserError(f"sweep: {item}: only existing keys can be swept (key=values)")
        if any(a.key == key for a in axes):
            raise UserError(f"sweep: {key} is swept twice")
        if override.is_interval_sweep():
            raise UserError(f"sweep: {item}: interval() has no list of values; use range() or a,b,c")
        if override.is_discrete_sweep():
            values = tuple(override.sweep_string_iterator())
            parsed = tuple(override.sweep_iterator())
        else:
            text_value = override.get_value_element_as_str()
            values, parsed = ((text_value,), (override.value(),)) if text_value else ((), ())
        if not values:
            raise UserError(f"sweep: {item}: no values")
        twice = sorted({v for v in values if values.count(v) > 1})
        if twice:
            raise UserError(f"sweep: {key}: {', '.join(twice)} listed twice")
        axes.append(Axis(key, values, parsed))
    return axes


def check_axes(axes: Sequence[Axis], base: Mapping[str, Any], config_dir: Path) -> None:
    """Each swept key exists in the base tree (or is a config group, e.g. ``experiment``) and
    each value has the type of the base value (a number for a number, a list for a list)."""
    for axis in axes:
        if (config_dir / axis.key.replace(".", "/")).is_dir():
            continue  # a config group: its options are checked when a point is composed
        try:
            default = icfg.value_at(base, axis.key)
        except KeyError as exc:
            raise UserError(f"sweep: unknown key {axis.key!r}{_close_keys(base, axis.key, exc)}") from None
        for text, value in zip(axis.values, axis.parsed):
            expected = _kind(default)
            if expected and value is not None and _kind(value) != expected:
                raise UserError(f"sweep: {axis.key}={text}: expected {expected} "
                                f"(the base value is {default!r})")


def _as_base_type(axis: Axis, value: str, base: Mapping[str, Any]) -> str:
    """``20`` for a float key is written ``20.0``: the composed tree then holds the same value as
    the base's 20.0, so a point at the base value shares the base's stage folders (and params)."""
    default = icfg.value_at(base, axis.key, None)
    parsed = axis.parsed[axis.values.index(value)]
    if isinstance(default, float) and isinstance(parsed, int) and not isinstance(parsed, bool):
        return repr(float(parsed))
    return value


def point_name(values: Mapping[str, str]) -> str:
    """``{"features.theta_deg": "10", "cage.planning.planner": "RRT"}`` ->
    ``"theta_deg=10,planner=RRT"`` (the last part of each key, the whole key where two agree)."""
    short = _short_keys(list(values))
    return ",".join(f"{short[k]}={_UNSAFE.sub('_', v)}" for k, v in values.items())


def default_name(axes: Sequence[Axis]) -> str:
    """``"theta_deg-planner"``: the swept keys' last parts."""
    short = _short_keys([a.key for a in axes])
    return "-".join(short[a.key] for a in axes)


def plan(base_overrides: Sequence[str], sweep: str, name: str | None = None,
         config_dir: str | Path | None = None) -> Sweep:
    """The points of ``sweep`` over ``base_overrides``: composed, validated, their stage folders.

    Raises UserError, one line, before any job: a bad sweep (see :func:`parse_sweep`,
    :func:`check_axes`), a bad name, or an impossible value at a point (``sweep point
    theta_deg=95: features.theta_deg=95: ...``).
    """
    root = Path(config_dir) if config_dir is not None else icfg.config_dir()
    axes = parse_sweep(sweep)
    base = compose_tree(list(base_overrides), config_dir=root)
    check_axes(axes, base, root)
    name = name or default_name(axes)
    if not _NAME.match(name) or name == Path(STAGES_DIR).name:
        raise UserError(f"sweep_name={name!r}: letters, digits and _ . + - only "
                        f"(not {Path(STAGES_DIR).name!r})")
    points: list[Point] = []
    for combo in itertools.product(*(a.values for a in axes)):
        values = {a.key: v for a, v in zip(axes, combo)}
        pname = point_name(values)
        if any(p.name == pname for p in points):
            pname = f"{pname},{len(points)}"
        overrides = [*base_overrides, *(f"{a.key}={_as_base_type(a, v, base)}"
                                        for a, v in zip(axes, combo))]
        try:
            cfg = compose_tree(overrides, config_dir=root)
            icfg.validate_dag(cfg)
        except UserError as exc:
            raise UserError(f"sweep point {pname}: {exc}") from None
        point = Point(pname, values, overrides, cfg)
        point.hashes = stage_hashes(cfg)
        point.folders = {s: f"{STAGES_DIR}/{s}-{h}" for s, h in point.hashes.items()}
        points.append(point)
    return Sweep(name, list(axes), points, list(base_overrides))


def stage_hashes(cfg: Mapping[str, Any]) -> dict[str, str]:
    """stage -> 10 hex digits of sha256 over the config it depends on (its keys, less the
    ignored ones and every stage's output folders) and its upstream stages' hashes."""
    hashes: dict[str, str] = {}
    folders = {f[1:].split("/")[0] for spec in STAGES.values() for f in spec.folders
               if f.startswith("@")}
    for stage, spec in STAGES.items():
        skip = {*spec.ignore, *folders}
        part = {key: _without(icfg.value_at(cfg, key, None), key, skip) for key in spec.keys}
        part["after"] = {s: hashes[s] for s in spec.after}
        text = json.dumps([stage, part], sort_keys=True, default=str)
        hashes[stage] = hashlib.sha256(text.encode()).hexdigest()[:10]
    return hashes


def module_config(point: Point) -> dict:
    """The ``config`` of the point's Snakemake module: what ``--config overrides=`` would be."""
    return {"overrides": shlex.join(point.module_overrides())}


def describe(sweep: Sweep) -> str:
    """A table of the points and their stage folders (``icrcage sweep plan``)."""
    rows = [f"sweep {sweep.name}: {len(sweep.points)} points over {', '.join(a.key for a in sweep.axes)}"]
    for p in sweep.points:
        folders = " ".join(f"{s}-{h}" for s, h in p.hashes.items())
        rows.append(f"  {p.name}: {folders}")
    for stage in STAGES:
        n = len({p.hashes[stage] for p in sweep.points})
        rows.append(f"  {stage}: {n} distinct")
    return "\n".join(rows)


# --------------------------------------------------------------------------------------------
# helpers


def _without(value: Any, key: str, skip: set[str]) -> Any:
    """``value`` (at ``key``) without the dotted keys in ``skip``."""
    if not isinstance(value, Mapping):
        return value
    return {k: _without(v, f"{key}.{k}", skip) for k, v in value.items() if f"{key}.{k}" not in skip}


def _owner(key: str) -> str:
    """The stage whose folders hold the whole folder of config key ``key``."""
    return next(stage for stage, spec in STAGES.items() if f"@{key}" in spec.folders)


def _relative_to_results(folder: Any, key: str) -> str:
    """``results/features`` -> ``features``; a folder outside results/ keeps its last part."""
    if not isinstance(folder, str) or not folder:
        raise UserError(f"{key}={folder!r}: expected a folder")
    path = Path(folder)
    parts = path.parts
    return "/".join(parts[1:]) if len(parts) > 1 and parts[0] == "results" else path.name


def _kind(value: Any) -> str | None:
    if isinstance(value, bool):
        return "true or false"
    if isinstance(value, (int, float)):
        return "a number"
    if isinstance(value, str):
        return "a string"
    if isinstance(value, (list, tuple)):
        return "a list"
    if isinstance(value, Mapping):
        return "a mapping"
    return None  # null in the base: anything goes, validation decides


def _short_keys(keys: Sequence[str]) -> dict[str, str]:
    last = [k.rsplit(".", 1)[-1] for k in keys]
    return {k: (s if last.count(s) == 1 else k) for k, s in zip(keys, last)}


def _close_keys(base: Mapping[str, Any], key: str, exc: KeyError) -> str:
    parent = key.rsplit(".", 1)[0] if "." in key else ""
    node = icfg.value_at(base, parent, None) if parent else base
    if not isinstance(node, Mapping):
        return ""
    close = difflib.get_close_matches(key.rsplit(".", 1)[-1], [str(k) for k in node], n=3)
    return f" (did you mean: {', '.join(f'{parent}.{c}' if parent else c for c in close)})" if close else ""
