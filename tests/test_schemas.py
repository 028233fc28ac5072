"""Every section of the config tree has a typed schema; the YAML is the one place of defaults.

* each mapping section of the composed tree (experiments paper and quick) is in
  :data:`icrcage.schemas.SCHEMAS` and parses into its schema, and validating changes no value;
* every field of every schema is required (:func:`icrcage.schema.required_fields`): a default in
  Python would be a second copy of the YAML's;
* no module of ``src/icrcage`` keeps a copy of a default: no module-level constant named like
  ``DEFAULTS`` holding a dict, and no dict literal repeating entries of a section of the tree;
* a bad value is one line naming the key and the reason (unknown key, wrong type, out of range,
  a cross-key check), through :func:`icrcage.schemas.compose`.
"""

from __future__ import annotations

import ast
import re
import subprocess
import sys
from pathlib import Path

import pytest

from icrcage import config, schemas
from icrcage.errors import UserError
from icrcage.schema import Section, required_fields

SRC = Path(__file__).resolve().parents[1] / "src"
EXPERIMENTS = ["paper", "quick"]


@pytest.fixture(scope="module", params=EXPERIMENTS)
def tree(request):
    return config.compose_unchecked([f"experiment={request.param}"])


def test_every_section_has_a_schema_and_parses(tree):
    sections = {name for name, value in tree.items() if isinstance(value, dict)}
    assert sections, "no section composed"
    missing = sorted(sections - set(schemas.SCHEMAS))
    assert not missing, f"sections without a schema in icrcage.schemas.SCHEMAS: {missing}"
    for name in sorted(sections):
        parsed = schemas.SCHEMAS[name].check(tree[name], name)
        assert isinstance(parsed, Section)


def test_validating_changes_no_value(tree):
    """The stages get the composed values themselves, not a model's dump of them."""
    experiment = tree["name"]
    assert schemas.compose([f"experiment={experiment}"]) == tree


def test_every_field_is_required():
    assert schemas.SCHEMAS
    for name, schema in schemas.SCHEMAS.items():
        assert issubclass(schema, Section), name
        fields = required_fields(schema)  # raises for a field with a Python default
        assert fields, name


def test_required_fields_refuses_a_python_default():
    from typing import Annotated

    from pydantic import Field

    class Nested(Section):
        count: Annotated[int, Field(ge=1)] = 3

    class Outer(Section):
        inner: Nested

    with pytest.raises(ValueError, match="Nested.count has a Python default"):
        required_fields(Outer)


def _modules():
    return sorted((SRC / "icrcage").rglob("*.py"))


def _module_constants(tree: ast.Module):
    """(name, value node) of every module-level assignment."""
    for node in tree.body:
        if isinstance(node, ast.Assign):
            for target in node.targets:
                if isinstance(target, ast.Name):
                    yield target.id, node.value
        elif isinstance(node, ast.AnnAssign) and isinstance(node.target, ast.Name) and node.value:
            yield node.target.id, node.value


def _is_dict(node: ast.AST) -> bool:
    return isinstance(node, (ast.Dict, ast.DictComp)) or (
        isinstance(node, ast.Call) and isinstance(node.func, ast.Name) and node.func.id == "dict")


def test_no_module_level_defaults_dict():
    found = []
    for path in _modules():
        for name, value in _module_constants(ast.parse(path.read_text(encoding="utf-8"))):
            if re.search("default", name, re.IGNORECASE) and _is_dict(value):
                found.append(f"{path.relative_to(SRC)}: {name}")
    assert not found, ("Python copies of config defaults (they live in config/<stage>/"
                       f"default.yaml; use icrcage.config.section_defaults): {found}")


def _mappings(node, path=""):
    """(dotted path, mapping) of every mapping in the composed tree."""
    if isinstance(node, dict):
        yield path, node
        for key, value in node.items():
            yield from _mappings(value, f"{path}.{key}" if path else str(key))


def test_no_dict_literal_repeats_a_section():
    """A dict literal anywhere in the code whose entries (two or more, not flags) equal those of
    one mapping of the default tree is a copy of the YAML's defaults under another name."""
    defaults = list(_mappings(config.compose_unchecked([])))
    found = []
    for path in _modules():
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            if not isinstance(node, ast.Dict):
                continue
            entries = {}
            for key, value in zip(node.keys, node.values):
                if isinstance(key, ast.Constant) and isinstance(key.value, str):
                    try:
                        entries[key.value] = ast.literal_eval(value)
                    except ValueError:
                        continue
            for where, mapping in defaults:
                same = sorted(k for k, v in entries.items()
                              if k in mapping and not isinstance(v, bool)
                              and type(mapping[k]) is type(v) and mapping[k] == v)
                if len(same) >= 2:
                    found.append(f"{path.relative_to(SRC)}:{node.lineno} repeats {where}: {same}")
    assert not found, found


def test_schemas_are_cheap_to_import():
    code = ("import sys, icrcage.schemas; print(sorted(m for m in ('numpy', 'numba', 'pandas', "
            "'matplotlib', 'mlflow', 'torch', 'hydra', 'icrcage.icr.engine') if m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True,
                         env={"PYTHONPATH": str(SRC), "PATH": ""})
    assert out.stdout.strip() == "[]"


@pytest.mark.parametrize(("overrides", "line"), [
    # unknown key
    (["++mesh.bogus=1"], "mesh.bogus: unknown key"),
    (["++survey.groups.high.bogus=1"], "survey.groups.high.bogus: unknown key"),
    # wrong type
    (["tracking.enabled=3"], "tracking.enabled=3: input should be a valid boolean"),
    (["mesh.target_faces=many"], "mesh.target_faces='many': input should be a valid integer"),
    (["report.figures.dpi=1.5"], "report.figures.dpi=1.5: input should be a valid integer"),
    # out of range, enums
    (["mesh.target_faces=2"], "mesh.target_faces=2: input should be greater than or equal to 4"),
    (["mesh.min_component_fraction=1"], "mesh.min_component_fraction=1: input should be less"),
    (["icr.thetas=[10,95]"], "icr.thetas.1=95: outside (0, 90) degrees"),
    (["icr.thetas=[10,10.0]"], "icr.thetas=[10, 10.0]: an angle is listed twice"),
    (["icr.timing.backends=[cpu-t0]"], "icr.timing.backends.0='cpu-t0': icr variant 'cpu-t0'"),
    (["icr.max_opening=0"], "icr.max_opening=0: must be a number > 0"),
    (["mesh.cloud.method=marching"], "mesh.cloud.method='marching': input should be 'poisson'"),
    (["tracking.uri="], "tracking.uri='': string should have at least 1 character"),
    (["survey.kind=crowd"], "survey.kind='crowd': input should be 'expert' or 'volunteer'"),
    (["survey.name=a/b"], "survey.name='a/b': must be a plain folder name"),
    (["survey.groups.low.below=1.5"], "survey.groups.low.below=1.5: must be a number in [0, 1]"),
    (["report.figures.mesh_alpha=2"], "report.figures.mesh_alpha=2: input should be less"),
    # cross-key checks and an object's spec
    (["survey.per_object=99"], "survey.per_object=99: the expert plan's groups add up to"),
    (["survey.groups.low.below=0.9"], "survey.groups: low.below=0.9 must be under high.above"),
    (["mesh.objects.sphere_s.grid=0"], "mesh.objects.sphere_s.grid: expected a positive integer"),
    (["mesh.objects.cube.source=lego"], "mesh.objects.cube.source: unknown source 'lego'"),
])
def test_a_bad_value_is_one_line_naming_the_key(overrides, line):
    with pytest.raises(UserError) as info:
        schemas.compose(overrides)
    message = str(info.value)
    assert message.startswith(line), message
    assert "\n" not in message


def test_python_apis_fill_partial_sections_from_the_yaml():
    """The stages' Python APIs take partial sections; the missing keys come from the YAML."""
    from icrcage import tracking
    from icrcage.mesh.sources import object_names, option
    from icrcage.report.published import report_cfg
    from icrcage.survey.settings import check_section

    paper = config.compose_unchecked([])
    assert object_names({}) == object_names(paper["mesh"])
    assert option({}, "target_faces") == paper["mesh"]["target_faces"]
    assert report_cfg() == paper["report"]
    assert report_cfg({"figures": {"dpi": 50}})["figures"] == {**paper["report"]["figures"],
                                                              "dpi": 50}
    assert check_section({"per_object": 10, "groups": {"high": {"count": 2}, "low": {"count": 2},
                                                       "middle": {"count": 3},
                                                       "duplicates_per_group": 1}}
                         )["out_dir"] == paper["survey"]["out_dir"]
    assert tracking.settings({"enabled": False})["experiment"] == paper["tracking"]["experiment"]
