"""The survey in a real browser: Debian's chromium driven by Selenium 4 through /usr/bin/chromedriver
(nothing is downloaded), the app served by ``icrcage survey serve`` in a subprocess on 127.0.0.1.

Two raters label the expert plan, by clicks and by keys; one answer is undone; the page is closed
mid-survey and the server restarted; the survey resumes where it stopped and is finished; the
export holds exactly the answers given. A volunteer rater uses the slider and Skip. Screenshots of
both pages are Figures 11 and 12 (``fig11_survey_volunteer.png``, ``fig12_survey_expert.png``),
written under this test's results folder; ``ICRCAGE_SURVEY_FIGURES=DIR`` writes them to DIR
(``results/figures`` for the report) and ``ICRCAGE_SURVEY_DATA=DIR`` the exported rater files
(tests/data/survey keeps the ones the workflow test reads).

Skips, saying why, where chromium or chromium-driver is missing, except in CI
(``ICRCAGE_REQUIRE_BROWSER=1``, set by .ci/run, which installs them).
"""

import os
import shutil
import socket
import subprocess
import sys
import time
import urllib.error
import urllib.request
from pathlib import Path

import pandas as pd
import pytest

sys.path.insert(0, str(Path(__file__).parent))
from survey_helpers import objects_dir, small_plan  # noqa: E402

REPO = Path(__file__).resolve().parents[1]
DRIVER = Path("/usr/bin/chromedriver")
KEPT = REPO / "tests" / "data" / "survey"
LABELS = ("Worst", "Bad", "Mediocre", "Good", "Best")
VALUES = dict(zip(LABELS, (0.0, 0.25, 0.5, 0.75, 1.0)))


def _browser_missing() -> str | None:
    if shutil.which("chromium") is None:
        return "chromium is not installed (Debian: apt-get install chromium chromium-driver)"
    if not DRIVER.is_file():
        return f"{DRIVER} is missing (Debian: apt-get install chromium-driver)"
    try:
        import selenium  # noqa: F401
    except ImportError:
        return "selenium is not installed (the test extra of pyproject.toml)"
    return None


_missing = _browser_missing()
if _missing and os.environ.get("ICRCAGE_REQUIRE_BROWSER") == "1":
    raise RuntimeError(f"ICRCAGE_REQUIRE_BROWSER=1 but {_missing}")
pytestmark = pytest.mark.skipif(_missing is not None, reason=_missing or "")


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class Server:
    """``icrcage survey serve`` in a subprocess; ``start()`` waits until it answers."""

    def __init__(self, plan: Path, db: Path, objects: Path, kind: str, log: Path):
        self.args = [sys.executable, "-m", "icrcage.cli", "survey", "serve", "--plan", str(plan),
                     "--db", str(db), "--objects-dir", str(objects), "--host", "127.0.0.1",
                     f"survey.kind={kind}"]
        self.log, self.proc, self.port = log, None, None

    def start(self):
        self.port = _free_port()
        self.url = f"http://127.0.0.1:{self.port}"
        with open(self.log, "a") as fh:
            self.proc = subprocess.Popen([*self.args, "--port", str(self.port)], stdout=fh,
                                         stderr=subprocess.STDOUT, cwd=REPO)
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline:
            if self.proc.poll() is not None:
                raise AssertionError(f"the server stopped: {self.log.read_text()[-2000:]}")
            try:
                urllib.request.urlopen(self.url + "/", timeout=2)
            except urllib.error.HTTPError as exc:  # 403 on /: it is up
                if exc.code == 403:
                    return self
            except OSError:
                time.sleep(0.2)
        raise AssertionError("the server did not answer within 60 s")

    def stop(self):
        if self.proc is not None and self.proc.poll() is None:
            self.proc.terminate()
            self.proc.wait(timeout=30)
        self.proc = None


def _driver(profile: Path):
    from selenium import webdriver
    from selenium.webdriver.chrome.service import Service

    options = webdriver.ChromeOptions()
    options.binary_location = shutil.which("chromium")
    for arg in ("--headless=new", "--no-sandbox", "--disable-gpu", "--disable-background-networking",
                "--disable-component-update", "--no-first-run", "--disable-dev-shm-usage",
                f"--user-data-dir={profile}", "--window-size=1100,800"):
        options.add_argument(arg)
    return webdriver.Chrome(service=Service(str(DRIVER)), options=options)


def _invite(name: str, db: Path, url: str) -> str:
    out = subprocess.run([sys.executable, "-m", "icrcage.cli", "survey", "invite", name, "--db",
                          str(db), "--base-url", url], capture_output=True, text=True, cwd=REPO,
                         timeout=60)
    assert out.returncode == 0, out.stderr
    return out.stdout.strip()


def _wait(driver, predicate, timeout=20):
    from selenium.webdriver.support.ui import WebDriverWait

    return WebDriverWait(driver, timeout).until(lambda d: predicate(d))


def _progress(driver) -> str:
    from selenium.webdriver.common.by import By

    return driver.find_element(By.ID, "progress").text


def _shown(driver) -> int:
    from selenium.webdriver.common.by import By

    value = _wait(driver, lambda d: d.find_element(By.ID, "scene").get_attribute("data-grasp"))
    return int(value)


def _label(driver, answers: dict, name: str, how: str, total: int):
    """Answer the grasp on screen with label ``name``, by a click or by its key (1-5)."""
    from selenium.webdriver.common.action_chains import ActionChains
    from selenium.webdriver.common.by import By

    k = int(_progress(driver).split(" / ")[0])
    grasp = _shown(driver)
    if how == "click":
        button = driver.find_element(By.XPATH, f"//button[@aria-label='{name}']")
        assert button.accessible_name == name
        button.click()
    else:
        ActionChains(driver).send_keys(str(LABELS.index(name) + 1)).perform()
    _wait(driver, lambda d: _progress(d) == f"{k + 1} / {total}")
    answers.setdefault(grasp, []).append(VALUES[name])
    return grasp


def _expected(plan: pd.DataFrame, answers: dict[int, list[float]]) -> pd.DataFrame:
    """``object,i,j,label``: per grasp of the plan, the mean of the answers its showings got."""
    rows = []
    for gid, values in answers.items():
        r = plan.loc[gid]
        rows += [(r["object"], int(r["i"]), int(r["j"]), v) for v in values]
    frame = pd.DataFrame(rows, columns=["object", "i", "j", "label"])
    return frame.groupby(["object", "i", "j"], as_index=False)["label"].mean()


def test_expert_and_volunteer_surveys_in_chromium(tmp_path):
    from selenium.webdriver.common.by import By

    from icrcage.survey.plan import COLUMNS

    results = tmp_path / "results"
    figures = Path(os.environ.get("ICRCAGE_SURVEY_FIGURES") or results / "figures")
    figures.mkdir(parents=True, exist_ok=True)
    objects = objects_dir(tmp_path / "objects2d")
    plan = small_plan("expert", per_object=4)  # 2 objects x (4 + 1 duplicate) = 10 grasps
    plan_file = tmp_path / "plan.parquet"
    plan[list(COLUMNS)].to_parquet(plan_file)
    total = len(plan)
    db = results / "survey" / "survey.db"
    server = Server(plan_file, db, objects, "expert", tmp_path / "server.log").start()
    answers = {"test_alice": {}, "test_bob": {}}
    drivers = []
    try:
        links = {name: _invite(name, db, server.url) for name in answers}
        # alice: clicks and keys, one undo, then the page is closed mid-survey
        d = _driver(tmp_path / "profile-alice")
        drivers.append(d)
        d.get(links["test_alice"])
        _wait(d, lambda x: _progress(x) == f"0 / {total}")
        assert d.find_element(By.ID, "rater").text == "test_alice"
        names = [b.accessible_name for b in d.find_elements(By.CSS_SELECTOR, "button.label")]
        assert names == list(LABELS)
        _label(d, answers["test_alice"], "Worst", "click", total)
        undone = _label(d, answers["test_alice"], "Mediocre", "key", total)
        d.find_element(By.XPATH, "//button[normalize-space()='Undo']").click()
        _wait(d, lambda x: _progress(x) == f"1 / {total}")
        answers["test_alice"][undone].pop()
        if not answers["test_alice"][undone]:
            del answers["test_alice"][undone]
        assert _shown(d) == undone  # the undone grasp is asked again
        _label(d, answers["test_alice"], "Good", "key", total)
        _label(d, answers["test_alice"], "Best", "click", total)
        d.save_screenshot(str(figures / "fig12_survey_expert.png"))
        d.quit()
        drivers.remove(d)
        # the server restarts; alice resumes at the first unanswered grasp and finishes
        server.stop()
        server.start()
        d = _driver(tmp_path / "profile-alice-2")
        drivers.append(d)
        d.get(links["test_alice"].replace(links["test_alice"].split("/s/")[0], server.url))
        _wait(d, lambda x: _progress(x) == f"3 / {total}")
        for k in range(3, total):
            _label(d, answers["test_alice"], LABELS[(3 * k) % 5], "key" if k % 2 else "click", total)
        _wait(d, lambda x: "Thank you" in x.find_element(By.ID, "message").text)
        # bob: all by clicks, in his own order
        b = _driver(tmp_path / "profile-bob")
        drivers.append(b)
        b.get(links["test_bob"].replace(links["test_bob"].split("/s/")[0], server.url))
        _wait(b, lambda x: _progress(x) == f"0 / {total}")
        first_bob = _shown(b)
        for k in range(total):
            _label(b, answers["test_bob"], LABELS[(k + 1) % 5], "click", total)
        # a duplicate's two showings were answered: each rater answered every position once
        assert sum(len(v) for v in answers["test_alice"].values()) == total
        assert sum(len(v) for v in answers["test_bob"].values()) == total
        assert first_bob is not None
    finally:
        for d in drivers:
            d.quit()
        server.stop()

    out = tmp_path / "export"
    res = subprocess.run([sys.executable, "-m", "icrcage.cli", "survey", "export", "--db", str(db),
                          "--out", str(out)], capture_output=True, text=True, cwd=REPO, timeout=60)
    assert res.returncode == 0, res.stderr
    for name, given in answers.items():
        exported = pd.read_csv(out / f"D_{name}.csv")
        pd.testing.assert_frame_equal(exported, _expected(plan.set_index("position"), given),
                                      check_dtype=False)
        dup = pd.read_csv(out / f"duplicates_D_{name}.csv")
        assert len(dup) == (plan["duplicate_of"] >= 0).sum()
    keep = os.environ.get("ICRCAGE_SURVEY_DATA")
    if keep:
        Path(keep).mkdir(parents=True, exist_ok=True)
        for p in out.glob("*.csv"):
            shutil.copy2(p, Path(keep) / p.name)
    # the kept copies (read by the workflow test) are what this test makes
    for p in sorted(out.glob("*.csv")):
        assert (KEPT / p.name).read_text() == p.read_text(), f"{KEPT / p.name} differs from {p}"

    # the volunteer survey: the slider and Skip (Figure 11)
    vplan = small_plan("volunteer", per_object=3)
    vfile = tmp_path / "vplan.parquet"
    vplan[list(COLUMNS)].to_parquet(vfile)
    vdb = results / "survey" / "volunteer.db"
    server = Server(vfile, vdb, objects, "volunteer", tmp_path / "vserver.log").start()
    v = None
    try:
        v = _driver(tmp_path / "profile-vol")
        v.get(_invite("<script>alert(1)</script>", vdb, server.url))
        _wait(v, lambda x: _progress(x) == f"0 / {len(vplan)}")
        assert v.find_element(By.ID, "rater").text == "<script>alert(1)</script>"  # shown as text
        v.get(_invite("test_volunteer", vdb, server.url))
        _wait(v, lambda x: _progress(x) == f"0 / {len(vplan)}")
        slider = v.find_element(By.ID, "quality")
        assert slider.accessible_name == "Quality"
        g1 = _shown(v)
        v.execute_script("arguments[0].value = '0.8'; arguments[0].dispatchEvent(new Event('input'))",
                         slider)
        v.find_element(By.XPATH, "//button[normalize-space()='Submit']").click()
        _wait(v, lambda x: _progress(x) == f"1 / {len(vplan)}")
        g2 = _shown(v)
        v.save_screenshot(str(figures / "fig11_survey_volunteer.png"))
        v.find_element(By.XPATH, "//button[normalize-space()='Skip']").click()
        _wait(v, lambda x: _progress(x) == f"2 / {len(vplan)}")
    finally:
        if v is not None:
            v.quit()
        server.stop()
    from icrcage.survey.store import Store

    frame = Store(vdb).answers_frame().set_index("grasp")
    assert frame.loc[g1, "value"] == pytest.approx(0.8) and bool(frame.loc[g2, "skipped"])
    for fig in ("fig11_survey_volunteer.png", "fig12_survey_expert.png"):
        assert (figures / fig).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
