"""The survey's database (SQLAlchemy Core): the plan's grasps, the raters and their answers.

SQLite by default (a file, WAL journal, a busy timeout so that concurrent answers wait for each
other instead of failing); any SQLAlchemy URL (``postgresql://...``) works the same. Tables:

``meta``     key -> value: the survey's kind and the sha256 of its plan (a database serves one plan)
``grasps``   id (= the plan's position), object, i, j, grp, duplicate_of
``raters``   id, name (shown as text, any characters), token (the personal link's secret), created
``answers``  rater, grasp, value (NULL for a skipped grasp), skipped, shown_at, answered_at (Unix
             seconds); **unique (rater, grasp)**: a grasp is answered once per rater, so a second
             tab sending the same grasp gets a conflict and the first answer stays.

A rater's order is a permutation of the plan seeded by the rater's name (:func:`rater_order`);
the next grasp is the first one in that order without an answer, so a reload, a closed tab or a
restarted server resumes exactly there.
"""

from __future__ import annotations

import hashlib
import secrets
import time
from pathlib import Path

import numpy as np

from icrcage.errors import UserError

from .settings import db_url


def _schema():
    from sqlalchemy import (Boolean, Column, Float, ForeignKey, Integer, MetaData, String, Table,
                            Text, UniqueConstraint)

    md = MetaData()
    meta = Table("meta", md, Column("key", String(64), primary_key=True), Column("value", Text))
    grasps = Table("grasps", md, Column("id", Integer, primary_key=True, autoincrement=False),
                   Column("object", String(200), nullable=False),
                   Column("i", Integer, nullable=False), Column("j", Integer, nullable=False),
                   Column("grp", String(64), nullable=False),
                   Column("duplicate_of", Integer, nullable=False))
    raters = Table("raters", md, Column("id", Integer, primary_key=True),
                   Column("name", Text, nullable=False),
                   Column("token", String(64), nullable=False, unique=True),
                   Column("created_at", Float, nullable=False))
    answers = Table("answers", md, Column("id", Integer, primary_key=True),
                    Column("rater_id", Integer, ForeignKey("raters.id"), nullable=False),
                    Column("grasp_id", Integer, ForeignKey("grasps.id"), nullable=False),
                    Column("value", Float, nullable=True),
                    Column("skipped", Boolean, nullable=False, default=False),
                    Column("shown_at", Float, nullable=False),
                    Column("answered_at", Float, nullable=False),
                    UniqueConstraint("rater_id", "grasp_id", name="one_answer_per_grasp"))
    return md, meta, grasps, raters, answers


class Conflict(Exception):
    """The rater has already answered this grasp (another tab); the first answer stays."""


def plan_digest(plan) -> str:
    """sha256 of the plan's columns (object, i, j, group, duplicate_of, position)."""
    text = plan[["object", "i", "j", "group", "duplicate_of", "position"]].to_csv(index=False)
    return hashlib.sha256(text.encode()).hexdigest()


def rater_order(name: str, n: int) -> np.ndarray:
    """(n,) int64: the order in which rater ``name`` sees the plan's grasps (seeded by the name,
    so objects are mixed and two raters see different orders)."""
    seed = int.from_bytes(hashlib.sha256(name.encode("utf-8")).digest()[:8], "little")
    return np.random.default_rng(seed).permutation(n).astype(np.int64)


def sqlite_file(url: str) -> Path | None:
    """The file of an SQLite URL (``sqlite:///x.db``, or ``sqlite:///file:x.db?mode=ro&uri=true``
    in SQLite's own URI form); None for an in-memory database."""
    from sqlalchemy.engine import make_url

    u = make_url(url)
    database = u.database or ""
    if str(u.query.get("uri", "")).lower() in ("true", "1"):
        database = database.removeprefix("file:").split("?", 1)[0]
    return Path(database) if database and database != ":memory:" else None


class Store:
    """The database of one survey: ``Store(db)`` with a path or an SQLAlchemy URL."""

    def __init__(self, db: str | Path, create: bool = True):
        """``create=False``: an SQLite file that does not exist is a UserError (export, tables)
        instead of a new empty database."""
        from sqlalchemy import create_engine, event
        from sqlalchemy.exc import SQLAlchemyError

        self.url = db_url(db)
        self.label = str(db)
        sqlite = self.url.startswith("sqlite")
        path = sqlite_file(self.url) if sqlite else None
        if path is not None and not create and not path.is_file():
            raise UserError(f"{self.label}: no survey database (`icrcage survey serve` or "
                            "`invite` makes one)")
        if path is not None:
            folder = path.parent
            if folder.exists() and not folder.is_dir():
                raise UserError(f"{self.label}: cannot create the database there ({folder} is not "
                                "a folder)")
            if not folder.is_dir():
                try:
                    folder.mkdir(parents=True, exist_ok=True)
                except OSError as exc:
                    raise UserError(f"{self.label}: cannot create its folder ({exc.strerror})") from None
        kwargs = {"connect_args": {"timeout": 60, "check_same_thread": False}} if sqlite else {}
        try:
            self.engine = create_engine(self.url, pool_size=20, max_overflow=40, **kwargs) \
                if sqlite else create_engine(self.url, **kwargs)
        except (SQLAlchemyError, ImportError, ValueError) as exc:
            raise UserError(f"{self.label}: not a usable database ({type(exc).__name__}: {exc})") from None
        if sqlite:
            @event.listens_for(self.engine, "connect")
            def _pragmas(dbapi_conn, _record):
                cur = dbapi_conn.cursor()
                cur.execute("PRAGMA journal_mode=WAL")
                cur.execute("PRAGMA synchronous=NORMAL")
                cur.execute("PRAGMA foreign_keys=ON")
                cur.close()
        self.md, self.meta, self.grasps, self.raters, self.answers = _schema()
        try:
            self.md.create_all(self.engine)
            # a write now, so that a read-only file or folder fails here, in one line, not at the
            # first answer
            with self.engine.begin() as conn:
                self._set_meta(conn, "opened_at", repr(time.time()))
        except SQLAlchemyError as exc:
            reason = str(getattr(exc, "orig", exc)).splitlines()[0]
            raise UserError(f"{self.label}: cannot write the survey database ({reason})") from None

    # ---- meta and plan -----------------------------------------------------------------------

    def _set_meta(self, conn, key: str, value: str) -> None:
        from sqlalchemy import delete, insert

        conn.execute(delete(self.meta).where(self.meta.c.key == key))
        conn.execute(insert(self.meta).values(key=key, value=value))

    def get_meta(self, key: str) -> str | None:
        from sqlalchemy import select

        with self.engine.connect() as conn:
            return conn.execute(select(self.meta.c.value).where(self.meta.c.key == key)).scalar()

    def load_plan(self, plan, kind: str) -> None:
        """Store the plan's grasps (once). A database already holding another plan or kind is a
        UserError: its answers refer to that plan's positions."""
        from sqlalchemy import insert

        digest = plan_digest(plan)
        old_digest, old_kind = self.get_meta("plan_sha256"), self.get_meta("kind")
        if old_digest is not None:
            if old_digest != digest or old_kind != kind:
                raise UserError(f"{self.label}: holds the answers of another survey plan "
                                f"({old_kind}, sha256 {old_digest[:12]}); use another --db")
            return
        rows = [{"id": int(r.position), "object": str(r.object), "i": int(r.i), "j": int(r.j),
                 "grp": str(r.group), "duplicate_of": int(r.duplicate_of)}
                for r in plan.itertuples(index=False)]
        with self.engine.begin() as conn:
            conn.execute(insert(self.grasps), rows)
            self._set_meta(conn, "plan_sha256", digest)
            self._set_meta(conn, "kind", kind)

    def grasp_count(self) -> int:
        from sqlalchemy import func, select

        with self.engine.connect() as conn:
            return int(conn.execute(select(func.count()).select_from(self.grasps)).scalar())

    def grasp(self, grasp_id: int) -> dict | None:
        from sqlalchemy import select

        with self.engine.connect() as conn:
            row = conn.execute(select(self.grasps).where(self.grasps.c.id == grasp_id)).mappings().first()
        return dict(row) if row else None

    # ---- raters ------------------------------------------------------------------------------

    def invite(self, name: str) -> str:
        """A new rater called ``name``; returns the personal token (random, 32 hex digits)."""
        from sqlalchemy import insert

        name = str(name).strip()
        if not name:
            raise UserError("survey invite: the rater's name is empty")
        if len(name) > 200:
            raise UserError("survey invite: the rater's name is longer than 200 characters")
        token = secrets.token_hex(16)
        with self.engine.begin() as conn:
            conn.execute(insert(self.raters).values(name=name, token=token, created_at=time.time()))
        return token

    def rater(self, token: str | None) -> dict | None:
        """The rater whose token this is; None for a missing or forged one."""
        from sqlalchemy import select

        if not token or len(token) > 64:
            return None
        with self.engine.connect() as conn:
            row = conn.execute(select(self.raters).where(self.raters.c.token == token)).mappings().first()
        return dict(row) if row else None

    def rater_list(self) -> list[dict]:
        from sqlalchemy import select

        with self.engine.connect() as conn:
            return [dict(r) for r in conn.execute(select(self.raters).order_by(self.raters.c.id)).mappings()]

    # ---- answers -----------------------------------------------------------------------------

    def answered(self, rater_id: int) -> set[int]:
        from sqlalchemy import select

        with self.engine.connect() as conn:
            rows = conn.execute(select(self.answers.c.grasp_id)
                                .where(self.answers.c.rater_id == rater_id)).scalars()
            return set(rows)

    def next_grasp(self, rater: dict) -> tuple[int | None, int, int]:
        """(the rater's next unanswered grasp id or None when done, answered, total)."""
        n = self.grasp_count()
        done = self.answered(rater["id"])
        order = rater_order(rater["name"], n)
        left = order[~np.isin(order, np.fromiter(done, dtype=np.int64, count=len(done)))]
        return (int(left[0]) if len(left) else None), len(done), n

    def answer(self, rater_id: int, grasp_id: int, value: float | None, shown_at: float) -> None:
        """Store one answer (``value`` None: skipped), committed at once; :class:`Conflict` when
        the rater has answered that grasp already."""
        from sqlalchemy import insert
        from sqlalchemy.exc import IntegrityError

        try:
            with self.engine.begin() as conn:
                conn.execute(insert(self.answers).values(
                    rater_id=rater_id, grasp_id=grasp_id, value=value, skipped=value is None,
                    shown_at=shown_at, answered_at=time.time()))
        except IntegrityError:
            raise Conflict(grasp_id) from None

    def undo(self, rater_id: int) -> int | None:
        """Remove the rater's last answer; returns its grasp id (None when there is none)."""
        from sqlalchemy import delete, select

        with self.engine.begin() as conn:
            last = conn.execute(select(self.answers.c.id, self.answers.c.grasp_id)
                                .where(self.answers.c.rater_id == rater_id)
                                .order_by(self.answers.c.id.desc()).limit(1)).first()
            if last is None:
                return None
            conn.execute(delete(self.answers).where(self.answers.c.id == last.id))
            return int(last.grasp_id)

    def answers_frame(self):
        """Every answer joined with its rater and grasp: a DataFrame with columns rater, token,
        grasp, object, i, j, group, duplicate_of, value, skipped, shown_at, answered_at."""
        import pandas as pd
        from sqlalchemy import select

        a, g, r = self.answers, self.grasps, self.raters
        q = (select(r.c.name.label("rater"), r.c.id.label("rater_id"), a.c.grasp_id.label("grasp"),
                    g.c.object, g.c.i, g.c.j, g.c.grp.label("group"), g.c.duplicate_of, a.c.value,
                    a.c.skipped, a.c.shown_at, a.c.answered_at)
             .join(g, a.c.grasp_id == g.c.id).join(r, a.c.rater_id == r.c.id)
             .order_by(a.c.rater_id, a.c.id))
        with self.engine.connect() as conn:
            return pd.DataFrame(conn.execute(q).mappings().all(),
                                columns=["rater", "rater_id", "grasp", "object", "i", "j", "group",
                                         "duplicate_of", "value", "skipped", "shown_at",
                                         "answered_at"])
