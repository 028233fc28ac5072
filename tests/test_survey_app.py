"""The survey app's API and CLI on bad input (FastAPI TestClient, in process): every refusal has
its status and one clear message, and nothing is stored."""

import json
import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).parent))
from survey_helpers import objects_dir, small_plan  # noqa: E402

# starlette 1.x asks for httpx2 in its TestClient; httpx (in the lock) still works
pytestmark = pytest.mark.filterwarnings("ignore:Using `httpx` with `starlette.testclient`")


def _client(tmp_path, kind="expert"):
    from fastapi.testclient import TestClient

    from icrcage.survey.app import create_app, load_objects
    from icrcage.survey.store import Store

    store = Store(tmp_path / f"{kind}.db")
    plan = small_plan(kind)
    objects = load_objects(objects_dir(tmp_path / "objects2d"), sorted(set(plan["object"])))
    return TestClient(create_app(store, plan, kind, objects)), store, plan


def _rows(store):
    return len(store.answers_frame())


def test_tokens_are_checked(tmp_path):
    client, store, _ = _client(tmp_path)
    token = store.invite("alice")
    assert client.get(f"/s/{token}").status_code == 200
    for path in ("/", "/s/" + "0" * 32, "/s/x"):
        assert client.get(path).status_code == 403
    body = {"grasp": 0, "value": 0.5, "shown_at": 1.0}
    assert client.get("/api/next").status_code == 403  # no token
    r = client.post("/api/answer", json=body, headers={"X-Survey-Token": "f" * 32})
    assert r.status_code == 403 and r.json() == {"error": "missing or unknown survey token"}
    assert client.post("/api/undo", headers={"X-Survey-Token": token[:-1]}).status_code == 403
    assert _rows(store) == 0


@pytest.mark.parametrize("body, message", [
    (b'{"grasp": 0, "value": NaN, "shown_at": 5}', "not one of the labels"),
    (b'{"grasp": 0, "value": 0.3, "shown_at": 5}', "not one of the labels"),
    (b'{"grasp": 0, "value": 2, "shown_at": 5}', "not one of the labels"),
    (b'{"grasp": 0, "value": "0.5", "shown_at": 5}', "not a number"),
    (b'{"grasp": 0, "value": true, "shown_at": 5}', "not a number"),
    (b'{"grasp": 0, "skip": true, "shown_at": 5}', "no skip"),
    (b'{"grasp": 999, "value": 0.5, "shown_at": 5}', "not in the survey's plan"),
    (b'{"grasp": -1, "value": 0.5, "shown_at": 5}', "not in the survey's plan"),
    (b'{"grasp": "0", "value": 0.5, "shown_at": 5}', "not in the survey's plan"),
    (b'{"grasp": 0, "value": 0.5, "shown_at": 1e12}', "not a time"),
    (b'{"grasp": 0, "value": 0.5}', "not a time"),
    (b'[0, 0.5]', "JSON object"),
    (b'{not json', "not JSON"),
])
def test_bad_answers_are_400_and_store_nothing(tmp_path, body, message):
    client, store, _ = _client(tmp_path)
    token = store.invite("alice")
    r = client.post("/api/answer", content=body, headers={"X-Survey-Token": token})
    assert r.status_code == 400, r.text
    assert message in r.json()["error"]
    assert _rows(store) == 0


def test_volunteer_values_and_skip(tmp_path):
    client, store, _ = _client(tmp_path, "volunteer")
    token = store.invite("vol")
    head = {"X-Survey-Token": token}
    g = client.get("/api/next", headers=head).json()["grasp"]
    for bad in (1.5, -0.01):
        r = client.post("/api/answer", json={"grasp": g["id"], "value": bad, "shown_at": g["shown_at"]},
                        headers=head)
        assert r.status_code == 400 and "outside [0, 1]" in r.json()["error"]
    r = client.post("/api/answer", json={"grasp": g["id"], "value": 0.37, "shown_at": g["shown_at"]},
                    headers=head)
    assert r.status_code == 200 and r.json()["answered"] == 1
    g2 = r.json()["grasp"]
    r = client.post("/api/answer", json={"grasp": g2["id"], "skip": True, "shown_at": g2["shown_at"]},
                    headers=head)
    assert r.status_code == 200 and r.json()["answered"] == 2 and r.json()["grasp"]["id"] != g2["id"]
    frame = store.answers_frame().set_index("grasp")
    assert frame.loc[g["id"], "value"] == 0.37 and not frame.loc[g["id"], "skipped"]
    assert bool(frame.loc[g2["id"], "skipped"])


def test_second_tab_first_answer_wins(tmp_path):
    client, store, _ = _client(tmp_path)
    token = store.invite("alice")
    head = {"X-Survey-Token": token}
    tab1 = client.get("/api/next", headers=head).json()["grasp"]
    tab2 = client.get("/api/next", headers=head).json()["grasp"]
    assert tab1["id"] == tab2["id"]
    r1 = client.post("/api/answer", json={"grasp": tab1["id"], "value": 0.25,
                                          "shown_at": tab1["shown_at"]}, headers=head)
    r2 = client.post("/api/answer", json={"grasp": tab2["id"], "value": 1.0,
                                          "shown_at": tab2["shown_at"]}, headers=head)
    assert r1.status_code == 200 and r2.status_code == 409
    assert "first answer is kept" in r2.json()["message"]
    assert r2.json()["grasp"]["id"] != tab1["id"]  # the second tab moves on
    frame = store.answers_frame()
    assert len(frame) == 1 and frame["value"].tolist() == [0.25]


def test_undo_and_resume_order(tmp_path):
    from icrcage.survey.store import rater_order

    client, store, plan = _client(tmp_path)
    token = store.invite("bob")
    head = {"X-Survey-Token": token}
    order = rater_order("bob", len(plan)).tolist()
    assert order != rater_order("alice", len(plan)).tolist()
    seen = []
    for value in (0.0, 0.5, 1.0):
        g = client.get("/api/next", headers=head).json()["grasp"]
        seen.append(g["id"])
        client.post("/api/answer", json={"grasp": g["id"], "value": value, "shown_at": g["shown_at"]},
                    headers=head)
    assert seen == order[:3]
    r = client.post("/api/undo", headers=head)
    assert r.status_code == 200 and r.json()["answered"] == 2 and r.json()["grasp"]["id"] == order[2]
    assert store.answers_frame()["value"].tolist() == [0.0, 0.5]
    for _ in range(2):
        client.post("/api/undo", headers=head)
    r = client.post("/api/undo", headers=head)
    assert r.status_code == 409 and r.json()["message"] == "nothing to undo"


def test_names_are_escaped(tmp_path):
    client, store, _ = _client(tmp_path)
    token = store.invite("<script>alert(1)</script>")
    page = client.get(f"/s/{token}").text
    assert "<script>alert(1)</script>" not in page
    assert "&lt;script&gt;alert(1)&lt;/script&gt;" in page
    assert client.get(f"/s/{token}").headers["content-security-policy"] == "default-src 'self'"
    # every asset the page names is served here
    for asset in ("/static/survey.js", "/static/survey.css"):
        assert client.get(asset).status_code == 200
    assert "http" not in page.replace("http-equiv", "")


def test_a_database_for_another_plan_is_refused(tmp_path):
    from icrcage.errors import UserError
    from icrcage.survey.store import Store

    store = Store(tmp_path / "s.db")
    store.load_plan(small_plan(per_object=4), "expert")
    store.load_plan(small_plan(per_object=4), "expert")  # the same plan again: fine
    with pytest.raises(UserError, match="another survey plan"):
        store.load_plan(small_plan(per_object=5), "expert")


def _main(args, capsys):
    from icrcage.cli import main

    code = main(args)
    out, err = capsys.readouterr()
    return code, out, err


def test_cli_invite_export_and_bad_databases(tmp_path, capsys, monkeypatch):
    from icrcage.survey import store

    monkeypatch.chdir(tmp_path)  # a URL taken for a path would make folders here ("file:/...")
    db = tmp_path / "survey.db"
    export = ["survey", "export", "--db", str(db), "--out", str(tmp_path / "o")]
    code, out, err = _main(export, capsys)
    assert code == 2 and err.strip().splitlines() == [
        f"error: {db}: no survey database (`icrcage survey serve` or `invite` makes one)"]
    assert not db.exists()
    code, out, err = _main(["survey", "invite", "Ann Lee", "--db", str(db),
                            "--base-url", "http://lab.example:9000/"], capsys)
    assert code == 0 and out.startswith("http://lab.example:9000/s/") and len(out.strip()) == 26 + 32
    code, out, err = _main(export, capsys)  # an empty survey
    assert code == 2 and err.strip().splitlines() == [f"error: {db}: no answers yet, nothing to export"]
    assert not (tmp_path / "o").exists()
    blocker = tmp_path / "a-file"
    blocker.write_text("")
    code, out, err = _main(["survey", "invite", "x", "--db", str(blocker / "survey.db")], capsys)
    assert code == 2 and len(err.strip().splitlines()) == 1 and "is not a folder" in err
    readonly = f"sqlite:///file:{db}?mode=ro&uri=true"
    assert store.sqlite_file(readonly) == db and store.sqlite_file(f"sqlite:///{db}") == db
    code, out, err = _main(["survey", "invite", "x", "--db", readonly], capsys)
    assert code == 2 and len(err.strip().splitlines()) == 1
    assert "cannot write the survey database" in err and "readonly" in err
    assert not (tmp_path / "file:").exists()
    code, out, err = _main(["survey", "invite", "--db", str(db)], capsys)
    assert code == 2 and "exactly one rater NAME" in err


def test_invite_link_defaults_to_the_configured_host_and_port(tmp_path, capsys):
    db = str(tmp_path / "survey.db")
    code, out, err = _main(["survey", "invite", "Ann", "--db", db], capsys)
    assert code == 0 and out.startswith("http://127.0.0.1:8000/s/"), err  # survey.host, .port
    code, out, err = _main(["survey", "invite", "Bo", "--db", db, "survey.host=lab.example",
                            "survey.port=9001"], capsys)
    assert code == 0 and out.startswith("http://lab.example:9001/s/"), err


def test_serve_refuses_an_unwritable_database_in_one_line(tmp_path, capsys):
    from icrcage.survey.plan import COLUMNS

    plan = tmp_path / "plan.parquet"
    small_plan()[list(COLUMNS)].to_parquet(plan)
    blocker = tmp_path / "a-file"
    blocker.write_text("")
    code, out, err = _main(["survey", "serve", "--plan", str(plan), "--db", str(blocker / "s.db"),
                            "--objects-dir", str(objects_dir(tmp_path / "objects2d"))], capsys)
    assert code == 2 and err.strip().splitlines() == [
        f"error: {blocker / 's.db'}: cannot create the database there ({blocker} is not a folder)"]


def test_export_averages_duplicates_and_keeps_their_spread(tmp_path):
    import pandas as pd

    from icrcage.survey.export import export
    from icrcage.survey.store import Store

    store = Store(tmp_path / "s.db")
    plan = small_plan()
    store.load_plan(plan, "expert")
    a, b = store.invite("a/b c"), store.invite("a b c")  # the same file stem: ids appended
    ra, rb = store.rater(a), store.rater(b)
    dup = plan[plan["duplicate_of"] >= 0].iloc[0]
    store.answer(ra["id"], int(dup["duplicate_of"]), 0.25, 1.0)
    store.answer(ra["id"], int(dup["position"]), 0.75, 1.0)
    store.answer(ra["id"], 1, 1.0, 1.0)
    store.answer(rb["id"], 1, 0.0, 1.0)
    names = sorted(p.name for p in export(store, tmp_path / "out"))
    assert names == ["D_a_b_c_1.csv", "D_a_b_c_2.csv", "duplicates_D_a_b_c_1.csv",
                     "duplicates_D_a_b_c_2.csv"]
    labels = pd.read_csv(tmp_path / "out" / "D_a_b_c_1.csv")
    assert list(labels.columns) == ["object", "i", "j", "label"]
    row = labels[(labels["object"] == dup["object"]) & (labels["i"] == dup["i"])]
    assert row["label"].tolist() == [0.5]
    spread = pd.read_csv(tmp_path / "out" / "duplicates_D_a_b_c_1.csv")
    assert spread[["labels", "mean", "spread"]].values.tolist() == [["0.25;0.75", 0.5, 0.5]]
    pooled = pd.read_csv(export(store, tmp_path / "pool", pool="D_V")[0])
    assert pooled.loc[pooled["i"] == plan.loc[1, "i"], "label"].tolist() == [0.5]
    # the files are label files the feature stage reads
    from icrcage.grasp2d.labels import read_label_file

    assert len(read_label_file(tmp_path / "out" / "D_a_b_c_1.csv", {"square": 100, "circle": 100})) == 2
    json.dumps(names)


def test_serve_on_a_port_in_use_is_one_line(tmp_path, capsys):
    import socket

    from icrcage.survey.plan import COLUMNS

    plan = tmp_path / "plan.parquet"
    small_plan()[list(COLUMNS)].to_parquet(plan)
    with socket.socket() as busy:
        busy.bind(("127.0.0.1", 0))
        busy.listen()
        port = busy.getsockname()[1]
        code, out, err = _main(["survey", "serve", "--plan", str(plan), "--db", str(tmp_path / "s.db"),
                                "--objects-dir", str(objects_dir(tmp_path / "objects2d")),
                                "--port", str(port)], capsys)
    assert code == 2 and err.strip().splitlines()[-1] == (
        f"error: 127.0.0.1:{port}: cannot serve (Address already in use)")
