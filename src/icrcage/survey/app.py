"""The survey web app (FastAPI): one page per rater, a small JSON API, every asset served here.

Routes (the token is the secret of a rater's personal link, ``icrcage survey invite``):

``GET  /s/<token>``   the survey page (403 for a missing or forged token)
``GET  /static/...``  survey.js, survey.css: no CDN, raters may be offline from the internet
``GET  /api/next``    the rater's next grasp (object polygon, the two contacts), progress k / N
``POST /api/answer``  ``{"grasp": id, "value": v, "shown_at": t}`` (volunteer: ``"skip": true``
                      instead of a value); answers the next state
``POST /api/undo``    removes the rater's last answer; answers the next state (that grasp again)

The API takes the token from the header ``X-Survey-Token``: 403 without a valid one. Bad input
is 400 with nothing stored: a body that is not a JSON object, a grasp that is not in the plan, a
value outside the survey's set (expert: 0, 0.25, 0.5, 0.75, 1; volunteer: [0, 1]) or NaN, a
skip in the expert survey. A grasp the rater already answered (a second tab) is 409: **the first
answer wins**, the database's unique (rater, grasp) keeps one row, and the reply carries the next
state so that tab moves on. Each answer is committed before the reply.
"""

from __future__ import annotations

import html
import json
import math
import time
from importlib import resources
from pathlib import Path

# at module level: FastAPI resolves the handlers' annotations (``request: Request``) in this
# module's namespace; this module is imported only to serve
from fastapi import Request

from icrcage.errors import UserError

from .settings import EXPERT_LABELS, is_expert_value
from .store import Conflict, Store

TOKEN_HEADER = "X-Survey-Token"
#: how far in the future a client's ``shown_at`` may lie (clock skew), seconds
CLOCK_SKEW_S = 60.0


def load_objects(objects_dir, names) -> dict[str, dict]:
    """Polygon and contact points of each object of the plan, from ``<objects_dir>/<name>.json``
    (written by the feature stage): name -> {vertices, points, normals}."""
    out = {}
    for name in names:
        path = Path(objects_dir) / f"{name}.json"
        try:
            data = json.loads(path.read_text())
        except OSError:
            raise UserError(f"{path}: no object file for the plan's object {name!r} (run "
                            "`icrcage features` first, or pass --objects-dir)") from None
        except json.JSONDecodeError as exc:
            raise UserError(f"{path}: not JSON ({exc})") from None
        out[name] = {"vertices": data["vertices"], "points": data["contacts"]["points"],
                     "normals": data["contacts"]["normals"]}
    return out


def page_html(rater: dict, kind: str, total: int) -> str:
    """The survey page of one rater; every name in it is escaped."""
    name = html.escape(rater["name"])
    token = html.escape(rater["token"], quote=True)
    if kind == "expert":
        buttons = "\n".join(
            f'      <button type="button" class="label" aria-label="{label}" data-value="{value:g}">'
            f'{label} <kbd aria-hidden="true">{k}</kbd></button>'
            for k, (label, value) in enumerate(EXPERT_LABELS.items(), start=1))
        controls = (f'    <div class="labels">\n{buttons}\n    </div>\n'
                    '    <button type="button" id="undo" class="undo">Undo</button>')
        hint = ("How good is this grasp? Click a label or press 1 (Worst) … 5 (Best). "
                "Every grasp must be labelled to complete the survey.")
    else:
        controls = ('    <div class="slider"><span aria-hidden="true">0 bad</span>'
                    '<input type="range" id="quality" min="0" max="1" step="0.01" value="0.5" '
                    'aria-label="Quality"><span aria-hidden="true">1 good</span>'
                    '<output id="quality-value" for="quality">0.50</output></div>\n'
                    '    <button type="button" id="submit">Submit</button>\n'
                    '    <button type="button" id="skip">Skip</button>')
        hint = ("You pick the blue object up from a table with a pinch grasp at the two green "
                "circles. How good is that grasp, from 0 (bad) to 1 (good)? Skip, stop and come "
                "back whenever you like.")
    return f"""<!DOCTYPE html>
<html lang="en">
<head>
  <meta charset="utf-8">
  <meta name="viewport" content="width=device-width, initial-scale=1">
  <title>Grasp survey</title>
  <link rel="stylesheet" href="/static/survey.css">
</head>
<body>
  <main id="survey" data-token="{token}" data-kind="{kind}" data-total="{total}">
    <header>
      <h1>Grasp survey</h1>
      <p class="who">Rater: <span id="rater">{name}</span></p>
      <p id="progress" aria-live="polite">… / {total}</p>
    </header>
    <p class="hint">{hint}</p>
    <figure>
      <svg id="scene" role="img" aria-label="object and grasp" preserveAspectRatio="xMidYMid meet"></svg>
      <figcaption id="caption"></figcaption>
    </figure>
    <section class="controls">
{controls}
    </section>
    <p id="message" role="status"></p>
  </main>
  <script src="/static/survey.js"></script>
</body>
</html>
"""


def create_app(store: Store, plan, kind: str, objects: dict[str, dict]):
    """The FastAPI app serving ``plan`` (a DataFrame, positions 0..N-1) from ``store``."""
    from fastapi import FastAPI
    from fastapi.responses import HTMLResponse, JSONResponse, Response
    from starlette.concurrency import run_in_threadpool
    from starlette.staticfiles import StaticFiles

    store.load_plan(plan, kind)
    total = len(plan)
    grasps = {int(r.position): (str(r.object), int(r.i), int(r.j)) for r in plan.itertuples()}
    static = resources.files("icrcage.survey").joinpath("static")

    app = FastAPI(title="icrcage grasp survey", docs_url=None, redoc_url=None, openapi_url=None)
    app.mount("/static", StaticFiles(directory=str(static)), name="static")

    @app.middleware("http")
    async def no_outside_assets(request, call_next):
        response = await call_next(request)
        # everything comes from this server; nothing is fetched elsewhere
        response.headers["Content-Security-Policy"] = "default-src 'self'"
        response.headers["Cache-Control"] = "no-store"
        return response

    def error(status: int, message: str):
        return JSONResponse({"error": message}, status_code=status)

    def state(rater: dict, message: str | None = None) -> dict:
        gid, done, n = store.next_grasp(rater)
        out = {"answered": done, "total": n, "done": gid is None, "kind": kind}
        if message:
            out["message"] = message
        if gid is not None:
            name, i, j = grasps[gid]
            obj = objects[name]
            out["grasp"] = {"id": gid, "object": name, "vertices": obj["vertices"],
                            "contacts": [obj["points"][i], obj["points"][j]],
                            "normals": [obj["normals"][i], obj["normals"][j]],
                            "shown_at": time.time()}
        return out

    async def who(request: Request):
        return await run_in_threadpool(store.rater, request.headers.get(TOKEN_HEADER))

    @app.get("/", response_class=HTMLResponse)
    async def index():
        return HTMLResponse("<!DOCTYPE html><title>Grasp survey</title><p>This survey needs your "
                            "personal link.</p>", status_code=403)

    @app.get("/s/{token}", response_class=HTMLResponse)
    async def survey_page(token: str):
        rater = await run_in_threadpool(store.rater, token)
        if rater is None:
            return HTMLResponse("<!DOCTYPE html><title>Grasp survey</title><p>Unknown link: ask "
                                "for your personal survey link.</p>", status_code=403)
        return HTMLResponse(page_html(rater, kind, total))

    @app.get("/api/next")
    async def next_grasp(request: Request):
        rater = await who(request)
        if rater is None:
            return error(403, "missing or unknown survey token")
        return await run_in_threadpool(state, rater)

    @app.post("/api/answer")
    async def answer(request: Request):
        rater = await who(request)
        if rater is None:
            return error(403, "missing or unknown survey token")
        try:
            body = json.loads(await request.body())
        except (ValueError, UnicodeDecodeError):
            return error(400, "the body is not JSON")
        if not isinstance(body, dict):
            return error(400, "the body must be a JSON object")
        gid = body.get("grasp")
        if not isinstance(gid, int) or isinstance(gid, bool) or gid not in grasps:
            return error(400, f"grasp {gid!r} is not in the survey's plan")
        shown = body.get("shown_at")
        now = time.time()
        if (isinstance(shown, bool) or not isinstance(shown, (int, float)) or not math.isfinite(shown)
                or not 0 < shown <= now + CLOCK_SKEW_S):
            return error(400, f"shown_at {shown!r} is not a time (Unix seconds, not in the future)")
        if body.get("skip") is True:
            if kind == "expert":
                return error(400, "the expert survey has no skip: every grasp gets a label")
            value = None
        else:
            value = body.get("value")
            if isinstance(value, bool) or not isinstance(value, (int, float)):
                return error(400, f"value {value!r} is not a number")
            value = float(value)
            if kind == "expert" and not is_expert_value(value):
                return error(400, f"value {value!r} is not one of the labels 0, 0.25, 0.5, 0.75, 1")
            if kind == "volunteer" and not (math.isfinite(value) and 0.0 <= value <= 1.0):
                return error(400, f"value {value!r} is outside [0, 1]")
        try:
            await run_in_threadpool(store.answer, rater["id"], gid, value, float(shown))
        except Conflict:
            return JSONResponse(await run_in_threadpool(
                state, rater, "this grasp was already answered (in another tab or window): the "
                "first answer is kept"), status_code=409)
        return await run_in_threadpool(state, rater)

    @app.post("/api/undo")
    async def undo(request: Request):
        rater = await who(request)
        if rater is None:
            return error(403, "missing or unknown survey token")
        undone = await run_in_threadpool(store.undo, rater["id"])
        if undone is None:
            return JSONResponse(await run_in_threadpool(state, rater, "nothing to undo"),
                                status_code=409)
        return await run_in_threadpool(state, rater)

    @app.get("/favicon.ico")
    async def favicon():
        return Response(status_code=204)

    return app
