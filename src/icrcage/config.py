"""The pipeline's configuration: one Hydra tree in the repository's ``config/`` folder.

``compose(overrides)`` composes it with Hydra's compose API (the defaults list of
``config/config.yaml``, an experiment preset, then ``key=value`` overrides) and returns plain builtin
types, validated. The Snakefile composes it once; each stage CLI composes the same tree itself, so
``icrcage <stage> key=value ...`` runs a stage alone on the same configuration.

Hydra and OmegaConf are imported when a tree is composed, so importing this module stays cheap.
A composed tree is kept in a small cache keyed by the override list, every file of the config
folder and the Hydra/OmegaConf versions: a workflow composes the same tree in its main process,
in each cluster job that re-reads the Snakefile (twice: the job script and its ``srun`` step)
and in each stage CLI, and Hydra takes about half a second each time. ``ICRCAGE_CONFIG_CACHE``
names the cache folder (default ``$XDG_CACHE_HOME/icrcage/config``, else
``~/.cache/icrcage/config``); ``0`` turns it off.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import os
import re
import shlex
import tempfile
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any

from icrcage.errors import UserError

#: The sections of the tree, one per stage.
STAGES = ("mesh", "icr", "report", "tracking")
#: Backends of the ICR engine (``icrcage icr --backend``); ``auto`` is ``cuda`` where a GPU is usable,
#: else ``cpu`` (its summaries record the one that ran).
BACKENDS = ("reference", "cpu", "cuda", "auto")
#: Environment variable naming the config folder (the Snakefile sets it for its jobs).
ENV_CONFIG_DIR = "ICRCAGE_CONFIG_DIR"
#: Environment variable naming the folder of composed trees; "0" turns the cache off.
ENV_CONFIG_CACHE = "ICRCAGE_CONFIG_CACHE"

_VARIANT = re.compile(r"^(?P<backend>[A-Za-z0-9_]+)-t(?P<threads>-?[0-9]+)$")


def config_dir() -> Path:
    """The folder holding ``config.yaml``.

    ``$ICRCAGE_CONFIG_DIR`` when set, else the repository's ``config/`` (next to ``src/``), else
    ``./config``.
    """
    env = os.environ.get(ENV_CONFIG_DIR)
    if env:
        return Path(env).resolve()
    repo = Path(__file__).resolve().parents[2] / "config"
    if (repo / "config.yaml").is_file():
        return repo
    return (Path.cwd() / "config").resolve()


#: a Hydra override's start (``key=``, ``+key=``, ``++key=``, ``~key``): two of them in one word
#: mean that a quote was put back at the wrong end (see :func:`split_overrides`)
_OVERRIDE_START = re.compile(r"(?:^|\s)(?:\+{0,2}[A-Za-z_][\w.@/-]*=|~[A-Za-z_])")


def split_overrides(text: str | None) -> list[str]:
    """Split a command-line override string (``"experiment=quick icr.thetas=[10,20]"``) with shlex.

    Snakemake strips quote characters from both ends of a ``--config`` value, so
    ``--config overrides="a=1 'b=[x,y]'"`` reaches the Snakefile as ``a=1 'b=[x,y]``. When the text
    does not split, the quote is put back at the end or the start where that gives words that are
    one override each (a word holding two overrides means the quote went to the wrong end); if
    neither or both do, UserError.
    """
    if not text:
        return []
    try:
        return shlex.split(text)
    except ValueError as exc:
        error = exc
    splits = []
    for quote in ("'", '"'):
        for candidate in (text + quote, quote + text):
            try:
                words = shlex.split(candidate)
            except ValueError:
                continue
            if all(len(_OVERRIDE_START.findall(w)) <= 1 for w in words) and words not in splits:
                splits.append(words)
    if len(splits) == 1:
        return splits[0]
    raise UserError(f"overrides {text!r}: {error}") from None


def compose(overrides: Iterable[str] = (), config_dir: str | os.PathLike | None = None,
            schemas: Mapping[str, Any] | None = None) -> dict:
    """Compose the tree with Hydra, apply ``overrides``, validate, return plain builtin types.

    ``schemas`` maps a section name to its schema (a :class:`icrcage.schema.Section` subclass);
    :func:`icrcage.schemas.compose` passes every stage's. Raises :class:`UserError` (one line) for
    an unknown experiment or option, an unknown key, a bad override, and impossible values (see
    :func:`validate`).
    """
    data = compose_unchecked(overrides, config_dir)
    # validated every time: the checks may be newer than the cached tree
    validate(data, schemas)
    return data


def compose_unchecked(overrides: Iterable[str] = (),
                      config_dir: str | os.PathLike | None = None) -> dict:
    """The composed tree as plain builtin types, not validated (cached, see the module text)."""
    overrides = [str(o) for o in overrides]
    root = Path(config_dir).resolve() if config_dir is not None else globals()["config_dir"]()
    if not (root / "config.yaml").is_file():
        raise UserError(f"{root}: no config.yaml (set {ENV_CONFIG_DIR} to the config folder)")
    cached = _cache_path(root, overrides)
    data = _read_cached(cached)
    if data is None:
        data = _hydra_compose(root, overrides)
        _write_cached(cached, data)
    return data


def section_defaults(name: str, config_dir: str | os.PathLike | None = None) -> dict:
    """The ``name`` section of the tree composed with no override (a fresh copy): the defaults a
    stage's Python API fills in for the keys a caller leaves out, read from the YAML, never
    copied into Python."""
    import copy

    tree = compose_unchecked((), config_dir)
    return copy.deepcopy(section(tree, name))


def _hydra_compose(root: Path, overrides: list[str]) -> dict:
    from hydra import compose as hydra_compose
    from hydra import initialize_config_dir
    from hydra.errors import HydraException, MissingConfigException
    from omegaconf import OmegaConf
    from omegaconf.errors import OmegaConfBaseException

    try:
        with initialize_config_dir(config_dir=str(root), version_base=None, job_name="icrcage"):
            cfg = hydra_compose(config_name="config", overrides=overrides)
        return OmegaConf.to_container(cfg, resolve=True, throw_on_missing=True)
    except MissingConfigException as exc:
        raise UserError(_missing_option_message(root, exc)) from None
    except (HydraException, OmegaConfBaseException) as exc:
        raise UserError(f"config: {_one_line(exc)}") from None


def _cache_path(root: Path, overrides: list[str]) -> Path | None:
    """Where the tree composed from ``root`` and ``overrides`` is kept; None: no cache."""
    folder = os.environ.get(ENV_CONFIG_CACHE, "")
    if folder == "0":
        return None
    from importlib.metadata import version

    try:
        if not folder:
            base = os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache"
            folder = Path(base) / "icrcage" / "config"
        key = hashlib.sha256()
        key.update(json.dumps([version("hydra-core"), version("omegaconf"), overrides]).encode())
        # every file Hydra could read, by name and content: an edited default or experiment is
        # a new key, never a stale tree
        for path in sorted(p for p in root.rglob("*") if p.is_file()):
            key.update(path.relative_to(root).as_posix().encode() + b"\0")
            key.update(path.read_bytes() + b"\0")
    except (OSError, RuntimeError):  # an unreadable file, no home folder: compose uncached
        return None
    return Path(folder) / f"{key.hexdigest()}.json"


def _read_cached(path: Path | None) -> dict | None:
    if path is None:
        return None
    try:
        data = json.loads(path.read_text())
    except (OSError, ValueError):  # absent, unreadable or cut short: compose again
        return None
    return data if isinstance(data, dict) else None


def _write_cached(path: Path | None, data: dict) -> None:
    """Keep ``data`` at ``path`` (written whole, then renamed: parallel jobs never read half a
    file); a cache that cannot be written (read-only home) is skipped."""
    if path is None:
        return
    try:
        text = json.dumps(data)
    except (TypeError, ValueError):
        return
    if json.loads(text) != data:  # e.g. an integer key would come back as a string
        return
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(dir=path.parent, suffix=".tmp")
    except OSError:
        return
    try:
        with os.fdopen(fd, "w") as fh:
            fh.write(text)
        os.replace(tmp, path)
    except OSError:
        with contextlib.suppress(OSError):
            os.unlink(tmp)


def yaml_field(path: str, convert: Any = None) -> Any:
    """A dataclass field whose default is the key ``path`` (``"cage.physics.trials"``) of the
    tree composed with no override, read when an instance leaves it out: a settings dataclass
    keeps no second copy of a YAML default. ``convert`` (e.g. ``tuple``) is applied to the value."""
    from dataclasses import field

    def read():
        name, *keys = path.split(".")
        value = section_defaults(name)
        for key in keys:
            value = value[key]
        return convert(value) if convert is not None else value

    return field(default_factory=read)


def merge_defaults(defaults: Mapping[str, Any], section: Mapping[str, Any] | None) -> dict:
    """``section`` over ``defaults``: nested mappings merged key by key, anything else replaced.

    A stage's Python API takes a partial section (a test's, a notebook's) and fills in the rest
    from :func:`section_defaults`.
    """
    out = dict(defaults)
    for key, value in (section or {}).items():
        base = defaults.get(key)
        out[key] = (merge_defaults(base, value)
                    if isinstance(base, Mapping) and isinstance(value, Mapping) else value)
    return out


def value_at(tree: Mapping[str, Any], key: str, default: Any = KeyError) -> Any:
    """The value at dotted ``key`` (``features.contacts.offset``) of ``tree``; a missing key
    gives ``default``, or KeyError (naming the first missing part) when none is given."""
    node: Any = tree
    for part in key.split("."):
        if not isinstance(node, Mapping) or part not in node:
            if default is KeyError:
                raise KeyError(part)
            return default
        node = node[part]
    return node


def section(cfg: Mapping[str, Any], name: str) -> dict:
    """The section of one stage (``mesh``, ``icr``, ``report``, ``tracking``, or any other
    top-level group of the tree) as a plain dict."""
    value = cfg.get(name)
    if not isinstance(value, Mapping):
        known = [k for k, v in cfg.items() if isinstance(v, Mapping)]
        raise UserError(f"config: no section {name!r} (sections: {', '.join(known)})")
    return dict(value)


# --------------------------------------------------------------------------------------------
# ICR variants ("<backend>-t<threads>") and theta folder names


def variant_name(backend: str, threads: int) -> str:
    """``("cpu", 2)`` -> ``"cpu-t2"``."""
    return f"{backend}-t{int(threads)}"


def parse_variant(variant: str) -> tuple[str, int]:
    """``"cpu-t2"`` -> ``("cpu", 2)``; raises UserError for a malformed or impossible variant."""
    match = _VARIANT.match(str(variant))
    if not match:
        raise UserError(f"icr variant {variant!r}: expected '<backend>-t<threads>', e.g. 'cpu-t2'")
    backend, threads = match["backend"], int(match["threads"])
    _check_backend(backend, f"icr variant {variant!r}")
    _check_threads(threads, f"icr variant {variant!r}")
    return backend, threads


def main_variant(icr: Mapping[str, Any]) -> str:
    """The variant whose results feed the figures: ``<icr.backend>-t<icr.threads>``."""
    return variant_name(icr["backend"], icr["threads"])


def icr_variants(icr: Mapping[str, Any]) -> list[str]:
    """Every variant run per object and theta: the main one, then the timed ones (no duplicates)."""
    out = [main_variant(icr)]
    for v in icr["timing"]["backends"]:
        if v not in out:
            out.append(v)
    return out


def timing_repeats(icr: Mapping[str, Any], variant: str) -> int:
    """How many times an ICR job of ``variant`` runs (the summary keeps the median times): timed
    variants ``icr.timing.repeats`` times unless ``icr.timing.repeats_by_variant`` names them,
    the others once."""
    timing = icr["timing"]
    if variant not in timing["backends"]:
        return 1
    return int((timing.get("repeats_by_variant") or {}).get(variant, timing["repeats"]))


def theta_label(theta: float) -> str:
    """Folder label of a theta: ``20`` -> ``"20"``, ``12.5`` -> ``"12.5"`` (``theta<label>``)."""
    theta = float(theta)
    return str(int(theta)) if theta.is_integer() else f"{theta:g}"


# --------------------------------------------------------------------------------------------
# Hydra overrides that reproduce a (narrowed) section


def to_overrides(prefix: str, section: Mapping[str, Any]) -> list[str]:
    """Hydra overrides (``++prefix.key=value``, one per leaf) that set ``section`` under ``prefix``.

    A Snakemake rule passes these to a stage CLI, so the command line carries exactly the values
    the job depends on (and Snakemake's params trigger reruns the job when one of them changes).
    Dicts are expanded key by key; lists and scalars are leaves.
    """
    out: list[str] = []
    for key, value in section.items():
        path = f"{prefix}.{key}"
        if isinstance(value, Mapping) and value:
            out.extend(to_overrides(path, value))
        else:
            out.append(f"++{path}={_hydra_value(value)}")
    return out


def _hydra_value(value: Any) -> str:
    if value is None:
        return "null"
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, (int, float)):
        return repr(value)
    if isinstance(value, str):
        if re.fullmatch(r"[A-Za-z_/.][A-Za-z0-9_\-/.:]*", value) and value.lower() not in (
            "null",
            "true",
            "false",
            "nan",
            "inf",
        ):
            return value
        # Hydra's quoted strings: escape quotes, and backslashes only before a quote or the end.
        escaped = re.sub(r'(\\*)("|$)', lambda m: m[1] * 2 + ("\\" + m[2] if m[2] else ""), value)
        return f'"{escaped}"'
    if isinstance(value, Mapping):
        return "{" + ",".join(f"{k}:{_hydra_value(v)}" for k, v in value.items()) + "}"
    if isinstance(value, (list, tuple)):
        return "[" + ",".join(_hydra_value(v) for v in value) + "]"
    raise UserError(f"config: cannot write {value!r} as a Hydra override")


# --------------------------------------------------------------------------------------------
# Validation


def validate(cfg: Mapping[str, Any], schemas: Mapping[str, Any] | None = None) -> None:
    """Raise UserError (one line) for an impossible value; return None when the tree is usable.

    Every section named in ``schemas`` is checked by its schema (``schema.check(section, name)``).
    Each key is checked on its own (a job composes the default tree plus the few keys it needs,
    so checks across keys would see a mix); :func:`validate_dag` checks how keys fit together.
    """
    schemas = dict(schemas or {})
    for name, schema in schemas.items():
        if name not in cfg:
            raise UserError(f"config: section {name!r} is missing")
        schema.check(cfg[name], name)


def validate_dag(cfg: Mapping[str, Any]) -> None:
    """Checks across keys for a whole pipeline run (the Snakefile): figure_theta among thetas."""
    icr = cfg["icr"]
    ft, thetas = icr["figure_theta"], list(icr["thetas"])
    if theta_label(ft) not in {theta_label(t) for t in thetas}:
        raise UserError(f"icr.figure_theta={ft}: must be one of icr.thetas={thetas}")


def _is_int(x: Any) -> bool:
    return isinstance(x, int) and not isinstance(x, bool)


def _check_threads(threads: Any, key: str) -> None:
    if not _is_int(threads) or threads < 1:
        raise UserError(f"{key}: threads={threads!r} must be an integer >= 1")


def _check_backend(backend: Any, key: str) -> None:
    if backend not in BACKENDS:
        raise UserError(f"{key}: unknown backend {backend!r} (choose from: {', '.join(BACKENDS)})")


def _one_line(exc: BaseException) -> str:
    text = " ".join(str(exc).split())
    # OmegaConf appends "full_key: ... object_type=..." context; keep the first sentence(s).
    text = re.sub(r"\s*full_key:.*$", "", text)
    return text or type(exc).__name__


def _missing_option_message(root: Path, exc: BaseException) -> str:
    """'unknown experiment 'foo' (choose from: paper, quick)' from Hydra's MissingConfigException."""
    msg = _one_line(exc)
    match = re.search(r"Could not find '(?P<group>[\w/]+)/(?P<option>[^']+)'", msg)
    if match:
        group, option = match["group"], match["option"]
        folder = root / group
        known = sorted(p.stem for p in folder.glob("*.yaml")) if folder.is_dir() else []
        choices = f" (choose from: {', '.join(known)})" if known else ""
        return f"unknown {group.replace('/', '.')} {option!r}{choices}"
    return f"config: {msg}"
