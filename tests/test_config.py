"""The Hydra tree in config/ composes into plain builtin types; impossible values are one-line errors."""

from __future__ import annotations

import json

import pytest

from icrcage import config as icfg
from icrcage import schemas
from icrcage.errors import UserError


def _plain(x) -> bool:
    if isinstance(x, dict):
        return all(isinstance(k, str) and _plain(v) for k, v in x.items())
    if isinstance(x, list):
        return all(_plain(v) for v in x)
    return x is None or isinstance(x, (str, int, float, bool))


@pytest.fixture(scope="module")
def paper():
    return icfg.compose([])


@pytest.fixture(scope="module")
def quick():
    return icfg.compose(["experiment=quick"])


def test_default_is_paper(paper):
    assert paper["name"] == "paper"
    assert paper == icfg.compose(["experiment=paper"])
    assert set(icfg.STAGES) <= set(paper)
    assert _plain(paper)
    json.dumps(paper)  # builtin types only
    icr = paper["icr"]
    assert icr["thetas"] == [10, 15, 20]
    assert icr["backend"] == "cpu" and icr["threads"] == 2 and icr["objects"] is None
    assert icr["timing"] == {"backends": ["reference-t1", "cpu-t1", "cpu-t2"], "repeats": 3,
                             "exclusive": True, "repeats_by_variant": {"reference-t1": 1}}
    assert [icfg.timing_repeats(icr, v) for v in ("reference-t1", "cpu-t1", "cpu-t2", "cpu-t16")
            ] == [1, 3, 3, 1]
    assert icr["figure_theta"] == 20
    mesh = paper["mesh"]
    assert mesh["target_faces"] == 20000
    assert {"sphere_s", "sphere_m", "sphere_l", "sphere", "cube", "banana"} <= set(mesh["objects"])
    assert mesh["objects"]["sphere_s"] == {"source": "icosphere", "grid": 4, "remesh": False}
    assert paper["tracking"]["uri"] == "sqlite:///results/mlflow.db"
    assert paper["tracking"]["artifacts"] == "results/mlruns"
    assert paper["tracking"]["experiment"] == "icrcage"


def test_quick_is_small(quick):
    assert quick["name"] == "quick"
    from icrcage.mesh.sources import object_names

    assert object_names(quick["mesh"]) == ["sphere_s", "sphere_m", "banana"]
    assert quick["mesh"]["objects"]["banana"]["remesh"] is True
    assert quick["mesh"]["target_faces"] == 2000
    assert quick["icr"]["thetas"] == [10, 20]
    assert quick["icr"]["timing"]["repeats"] == 1
    # the same DAG: same variants, same tables and figures
    assert icfg.icr_variants(quick["icr"]) == ["cpu-t2", "reference-t1", "cpu-t1"]
    assert quick["report"]["tables"].keys() == {"table1", "table2"}


def test_override_reaches_stage_section():
    cfg = icfg.compose(["experiment=quick", "icr.thetas=[10,20,30]", "mesh.target_faces=500"])
    assert icfg.section(cfg, "icr")["thetas"] == [10, 20, 30]
    assert icfg.section(cfg, "mesh")["target_faces"] == 500
    cfg = icfg.compose(icfg.split_overrides("experiment=quick 'icr.timing.backends=[cpu-t1]'"))
    assert cfg["icr"]["timing"]["backends"] == ["cpu-t1"]
    assert icfg.icr_variants(cfg["icr"]) == ["cpu-t2", "cpu-t1"]


def test_to_overrides_round_trip(quick):
    """A rule's narrowed section, passed as ++overrides, reaches the stage CLI unchanged."""
    section = {k: v for k, v in quick["mesh"].items() if k not in ("objects", "cloud")}
    section["objects"] = {"banana": quick["mesh"]["objects"]["banana"]}
    overrides = icfg.to_overrides("mesh", section) + icfg.to_overrides("report", quick["report"])
    cfg = icfg.compose(overrides)
    assert cfg["mesh"]["target_faces"] == 2000
    assert cfg["mesh"]["objects"]["banana"] == quick["mesh"]["objects"]["banana"]
    assert cfg["report"] == quick["report"]
    odd = {"s": "a b 'c'", "n": None, "f": 0.5, "l": [1, "x y"], "star": "*", "t": "true",
           "q": 'say "hi"', "bs": "a\\b", "end": "c:\\", "esc": 'x\\"y', "empty": ""}
    assert icfg.compose(icfg.to_overrides("report.extra", odd))["report"]["extra"] == odd


@pytest.mark.parametrize("experiment", ["paper", "quick"])
def test_every_section_round_trips_through_overrides(experiment):
    cfg = icfg.compose([f"experiment={experiment}"])
    for name, section in cfg.items():
        if isinstance(section, dict):
            again = icfg.compose([f"experiment={experiment}", *icfg.to_overrides(name, section)])
            assert again[name] == section, name


@pytest.mark.parametrize(
    ("overrides", "expected"),
    [
        (["icr.thetas=[0,20]"], "icr.thetas.0=0: outside (0, 90)"),
        (["icr.thetas=[10,90]"], "icr.thetas.1=90: outside (0, 90)"),
        (["icr.figure_theta=95"], "icr.figure_theta=95: outside (0, 90)"),
        (["icr.threads=0"], "icr.threads=0: input should be greater than or equal to 1"),
        (["icr.timing.backends=[cpu-t0]"], "threads=0"),
        (["icr.backend=gpu"], "icr.backend='gpu': input should be 'reference', 'cpu', 'cuda'"),
        (["icr.timing.backends=[warp-t2]"], "unknown backend 'warp'"),
        (["experiment=nope"], "unknown experiment 'nope' (choose from: paper, quick)"),
        (["icr.nope=1"], "icr.nope"),
        (["icr.thetas=[10"], "config:"),
        (["icr.timing.repeats=0"], "repeats"),
        (["icr.timing.repeats_by_variant.reference-t1=0"], "repeats_by_variant.reference-t1"),
        (["icr.timing.repeats_by_variant={gpu: 2}"], "gpu"),
        (["icr.timing.exclusive=3"], "icr.timing.exclusive"),
    ],
)
def test_impossible_values_are_one_line_user_errors(overrides, expected):
    with pytest.raises(UserError) as info:
        schemas.compose(overrides)
    message = str(info.value)
    assert expected in message
    assert "\n" not in message


def test_cross_key_checks_are_for_the_dag():
    """A job composes the default tree plus its own keys: no cross-key check may trip on that."""
    cfg = icfg.compose(["++icr.thetas=[12.5]"])  # figure_theta stays 20
    with pytest.raises(UserError, match=r"icr.figure_theta=20: must be one of icr.thetas=\[12.5\]"):
        icfg.validate_dag(cfg)
    icfg.validate_dag(icfg.compose(["icr.thetas=[12.5]", "icr.figure_theta=12.5"]))


def test_config_dir_env(tmp_path, monkeypatch):
    monkeypatch.setenv(icfg.ENV_CONFIG_DIR, str(tmp_path))
    assert icfg.config_dir() == tmp_path.resolve()
    with pytest.raises(UserError, match="no config.yaml"):
        icfg.compose([])


def _tree(root, experiment_text="name: x\nicr:\n  thetas: [10]\n"):
    import shutil

    shutil.copytree(icfg.config_dir(), root)
    (root / "experiment" / "x.yaml").write_text("# @package _global_\n" + experiment_text)
    return root


def test_composed_tree_is_cached_by_content(tmp_path, monkeypatch):
    cache = tmp_path / "cache"
    monkeypatch.setenv(icfg.ENV_CONFIG_CACHE, str(cache))
    root = _tree(tmp_path / "config")
    first = icfg.compose(["experiment=x", "icr.figure_theta=10"], config_dir=root)
    files = list(cache.glob("*.json"))
    assert len(files) == 1 and json.loads(files[0].read_text()) == first
    # a hit gives the same tree (types included) without Hydra
    import hydra

    monkeypatch.setattr(hydra, "compose", None)  # a call would fail
    again = icfg.compose(["experiment=x", "icr.figure_theta=10"], config_dir=root)
    assert again == first and json.dumps(again) == json.dumps(first)
    monkeypatch.undo()
    monkeypatch.setenv(icfg.ENV_CONFIG_CACHE, str(cache))
    # another override list, or an edited file, is another key: never a stale tree
    other = icfg.compose(["experiment=x", "icr.figure_theta=10", "icr.threads=1"],
                         config_dir=root)
    assert other["icr"]["threads"] == 1 and len(list(cache.glob("*.json"))) == 2
    (root / "experiment" / "x.yaml").write_text(
        "# @package _global_\nname: x\nicr:\n  thetas: [10, 30]\n")
    edited = icfg.compose(["experiment=x", "icr.figure_theta=10"], config_dir=root)
    assert edited["icr"]["thetas"] == [10, 30] and len(list(cache.glob("*.json"))) == 3


def test_cached_tree_is_validated_and_errors_are_not_cached(tmp_path, monkeypatch):
    cache = tmp_path / "cache"
    monkeypatch.setenv(icfg.ENV_CONFIG_CACHE, str(cache))
    root = _tree(tmp_path / "config")
    with pytest.raises(UserError, match="nope"):  # Hydra's error: nothing kept
        icfg.compose(["experiment=x", "nope=1"], config_dir=root)
    assert not list(cache.glob("*.json"))
    bad = ["experiment=x", "icr.figure_theta=10", "icr.threads=0"]
    for _ in range(2):  # composed, then read back: the checks stop it both times
        with pytest.raises(UserError, match="icr.threads"):
            schemas.compose(bad, config_dir=root)
    (path,) = cache.glob("*.json")
    path.unlink()
    # a cut-short cache file is composed again and replaced
    tree = icfg.compose(["experiment=x", "icr.figure_theta=10"], config_dir=root)
    (path,) = cache.glob("*.json")
    path.write_text(path.read_text()[:40])
    assert icfg.compose(["experiment=x", "icr.figure_theta=10"], config_dir=root) == tree
    assert json.loads(path.read_text()) == tree


def test_config_cache_off(tmp_path, monkeypatch):
    monkeypatch.setenv(icfg.ENV_CONFIG_CACHE, "0")
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    monkeypatch.setenv("HOME", str(tmp_path / "home"))
    assert icfg.compose(["experiment=quick"])["name"] == "quick"
    assert not any(tmp_path.rglob("*.json"))


def test_stage_section(paper):
    assert icfg.section(paper, "icr") is not paper["icr"] and icfg.section(paper, "icr") == paper["icr"]
    with pytest.raises(UserError, match="no section 'nope'"):
        icfg.section(paper, "nope")


def test_variants_and_labels():
    assert icfg.parse_variant("cpu-t2") == ("cpu", 2)
    assert icfg.variant_name("reference", 1) == "reference-t1"
    assert icfg.theta_label(20) == "20" and icfg.theta_label(20.0) == "20"
    assert icfg.theta_label(12.5) == "12.5"
    with pytest.raises(UserError):
        icfg.parse_variant("cpu2")


def test_import_is_cheap():
    import subprocess
    import sys

    code = "import sys, icrcage.config, icrcage.tracking, icrcage.cli; " \
           "print(','.join(m for m in ('hydra', 'omegaconf', 'mlflow') if m in sys.modules))"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == ""


def test_merge_defaults_merges_mappings_and_replaces_the_rest():
    defaults = {"a": 1, "b": {"c": 2, "d": [1, 2]}, "e": {"f": 3}}
    merged = icfg.merge_defaults(defaults, {"b": {"c": 5, "d": [9]}, "e": None, "g": 7})
    assert merged == {"a": 1, "b": {"c": 5, "d": [9]}, "e": None, "g": 7}
    assert defaults == {"a": 1, "b": {"c": 2, "d": [1, 2]}, "e": {"f": 3}}  # not modified
    assert icfg.merge_defaults(defaults, None) == defaults
