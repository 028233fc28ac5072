"""The schemas of the features, cage and physics sections (issue 17): the YAML parses into them,
an impossible value is one line naming its key, and validation passes the values on unchanged."""

from __future__ import annotations

import copy
import importlib

import pytest

from icrcage import config, schemas
from icrcage.errors import UserError

SECTIONS = {
    "features": ("icrcage.grasp2d.settings", "FeaturesSettings"),
    "cage": ("icrcage.cage.settings", "CageSettings"),
    "physics": ("icrcage.physics.settings", "PhysicsSettings"),
}


@pytest.mark.parametrize("section", sorted(SECTIONS))
def test_the_registry_holds_the_stage_schema(section):
    module, name = SECTIONS[section]
    mod = importlib.import_module(module)
    assert schemas.SCHEMAS[section] is getattr(mod, name)
    assert not hasattr(mod, "DEFAULTS")  # the YAML is the one place of the defaults


@pytest.mark.parametrize("experiment", ["paper", "quick"])
def test_every_experiment_parses_and_is_passed_on_unchanged(experiment):
    raw = config.compose_unchecked([f"experiment={experiment}"])
    tree = schemas.compose([f"experiment={experiment}"])
    for section, (module, _) in SECTIONS.items():
        assert tree[section] == raw[section]
        # the stage's own check returns the section as given, not the model's dump (no int
        # turned float, no tuple for a list)
        checked = importlib.import_module(module).check_section(copy.deepcopy(raw[section]))
        assert checked == raw[section]
        assert repr(checked) == repr(raw[section])


@pytest.mark.parametrize("section", sorted(SECTIONS))
def test_merged_fills_in_the_yaml(section):
    mod = importlib.import_module(SECTIONS[section][0])
    assert mod.merged({}) == config.section_defaults(section)
    assert mod.merged(None) == config.section_defaults(section)


def test_an_int_stays_an_int():
    from icrcage.physics.settings import check_section

    s = check_section({"force": 1, "squeeze": {"steps": 12}})
    assert s["force"] == 1 and type(s["force"]) is int
    assert s["squeeze"] == {**config.section_defaults("physics")["squeeze"], "steps": 12}


@pytest.mark.parametrize("override,line", [
    ("features.contacts.n=2",
     "features.contacts.n=2: input should be greater than or equal to 3"),
    ("features.contacts.offset=1.0",
     "features.contacts.offset=1.0: input should be less than 1"),
    ("features.bbox=diagonal", "features.bbox='diagonal': input should be 'oriented' or 'axis'"),
    ("features.theta_deg=90", "features.theta_deg=90: input should be less than 90"),
    ("features.max_opening=0", "features.max_opening=0: must be a number > 0 (object units), or "
                               "null for no limit"),
    ("features.max_opening=nan", "features.max_opening=nan: must be a number > 0 (object units), "
                                 "or null for no limit"),
    ("features.labels.physics=3", "features.labels.physics=3: input should be a valid string"),
    ("features.silhouettes.max_side=8",
     "features.silhouettes.max_side=8: input should be greater than or equal to 16"),
    ("features.silhouettes.folders=[{path:x,firs:2}]",
     "features.silhouettes.folders.0.firs: unknown key"),
    ("features.figures.mobility=[{object:square,i:1,j:-2,rotate_deg:0}]",
     "features.figures.mobility.0.j=-2: input should be greater than or equal to 0"),
    ("cage.planning.budget=0",
     "cage.planning.budget=0: input should be greater than or equal to 1"),
    ("cage.planning.goal_bias=1.5",
     "cage.planning.goal_bias=1.5: input should be less than or equal to 1"),
    ("cage.fingers.clearance=0", "cage.fingers.clearance=0: must be > 0 (fingers with no "
                                 "clearance touch the object at s0, neither valid nor invalid)"),
    ("cage.physics.bias=[1]",
     "cage.physics.bias=[1]: expected [ax, ay] (object radii per unit time squared)"),
    ("cage.score.weights={plan:0,length:0,turning:0,hold:0,time:0}",
     "cage.score.weights={'plan': 0, 'length': 0, 'turning': 0, 'hold': 0, 'time': 0}: "
     "the weights sum to 0"),
    ("cage.seed=true", "cage.seed=True: input should be a valid integer"),
    ("++cage.speed=1", "cage.speed: unknown key"),
    ("physics.squeeze.damping=1.5",
     "physics.squeeze.damping=1.5: input should be less than or equal to 1"),
    ("physics.enabled=1", "physics.enabled=1: input should be a valid boolean"),
    ("physics.friction=-0.5", "physics.friction=-0.5: input should be greater than or equal to 0"),
    ("physics.correlations.bins=1",
     "physics.correlations.bins=1: input should be greater than or equal to 2"),
    ("physics.dt=0", None),  # no such key: Hydra's own error
])
def test_an_impossible_value_is_one_line_naming_its_key(override, line):
    with pytest.raises(UserError) as exc:
        schemas.compose([override])
    text = str(exc.value)
    assert "\n" not in text
    if line is None:
        assert "physics.dt" in text
    else:
        assert text == line


def test_a_disabled_cage_section_is_checked_too():
    with pytest.raises(UserError, match=r"^cage\.planning\.queries=0: "):
        schemas.compose(["cage.enabled=false", "cage.planning.queries=0"])


def test_the_python_api_names_the_key_too():
    from icrcage.cage.settings import check_section as cage_check
    from icrcage.grasp2d.settings import check_section as features_check

    with pytest.raises(UserError, match=r"^features\.silhouettes\.smoothing\.resample_px=0: "):
        features_check({"silhouettes": {"smoothing": {"resample_px": 0}}})
    with pytest.raises(UserError, match=r"^cage\.planning\.planner='SBL': "):
        cage_check({"planning": {"planner": "SBL"}})
