"""docs/CONTRACT.md is true to the code: every name it lists imports, every signature it states holds.

The doc's format (stated in its first section): a code span, or a code-block line, that starts
with ``icrcage.`` names an importable object (a module, or a name inside one, or a dataclass
field); ``from icrcage.x import a, b`` lines in code blocks name ``icrcage.x.a`` and
``icrcage.x.b``. A name followed directly by a parenthesised list, ``icrcage.m.f(a, b=1, ...)``,
states f's signature: its parameters in that order, ``=value`` where the code has a default (the
same value where it is a Python literal), and a final ``...`` for further parameters that all have
defaults. A code span starting with ``icrcage <stage>`` is a command line: the stage exists, and
every ``--option`` and sub-command it shows is in that stage's ``--help``.
"""

from __future__ import annotations

import ast
import contextlib
import dataclasses
import io
import importlib
import inspect
import re
from pathlib import Path

import pytest

DOC = Path(__file__).resolve().parents[1] / "docs" / "CONTRACT.md"
NAME = r"icrcage(?:\.[A-Za-z_]\w*)+"


def _balanced(text: str, start: int) -> str | None:
    """The text inside the parentheses opening at ``text[start]``, or None if they never close."""
    depth = 0
    for k in range(start, len(text)):
        depth += {"(": 1, ")": -1}.get(text[k], 0)
        if depth == 0:
            return text[start + 1:k]
    return None


def references(doc: str) -> list[tuple[str, str | None]]:
    """(dotted name, parameter text or None) for every reference of ``doc``, in order."""
    found = []
    spans = re.findall(r"`([^`\n]+)`", re.sub(r"```.*?```", "", doc, flags=re.S))
    lines = [line.strip() for block in re.findall(r"```[^\n]*\n(.*?)```", doc, flags=re.S)
             for line in block.splitlines()]
    for text in spans + lines:
        imported = re.match(rf"from ({NAME}) import (.+)", text)
        if imported:
            found += [(f"{imported[1]}.{n.strip()}", None) for n in imported[2].split(",")]
            continue
        head = re.match(NAME, text)
        if head:
            params = _balanced(text, head.end()) if text[head.end():head.end() + 1] == "(" else None
            found.append((head[0], params))
    return found


def resolve(name: str):
    """Import the longest module prefix of ``name`` and walk the rest as attributes."""
    parts = name.split(".")
    for cut in range(len(parts), 0, -1):
        try:
            obj = importlib.import_module(".".join(parts[:cut]))
        except ModuleNotFoundError as exc:
            if exc.name and not ".".join(parts[:cut]).startswith(exc.name):
                raise  # a dependency is missing, not the documented module
            continue
        for attr in parts[cut:]:
            if dataclasses.is_dataclass(obj) and attr in {f.name for f in dataclasses.fields(obj)}:
                obj = dataclasses.MISSING  # a field: documented, but no class attribute
                continue
            if not hasattr(obj, attr):
                raise AttributeError(f"{name}: {'.'.join(parts[:cut])} has no {attr!r}")
            obj = getattr(obj, attr)
        return obj
    raise ModuleNotFoundError(name)


def _split_params(text: str) -> list[str]:
    """Top-level comma split (brackets and quotes respected)."""
    out, depth, current, quote = [], 0, "", None
    for ch in text:
        if quote:
            quote = None if ch == quote else quote
        elif ch in "\"'":
            quote = ch
        elif ch in "([{":
            depth += 1
        elif ch in ")]}":
            depth -= 1
        elif ch == "," and depth == 0:
            out.append(current.strip())
            current = ""
            continue
        current += ch
    if current.strip():
        out.append(current.strip())
    return out


def signature_problems(name: str, obj, params: str) -> list[str]:
    """What the stated parameter list gets wrong about ``obj``'s signature ([] if nothing)."""
    real = list(inspect.signature(obj).parameters.values())
    stated = _split_params(params)
    more = bool(stated) and stated[-1] == "..."
    stated = stated[:-1] if more else stated
    problems = []
    for k, text in enumerate(stated):
        pname, _, default = (s.strip() for s in text.partition("="))
        pname = pname.split(":")[0].strip().lstrip("*")
        if k >= len(real):
            problems.append(f"{name}: no parameter {pname!r} (it has {len(real)})")
            continue
        p = real[k]
        if p.name != pname:
            problems.append(f"{name}: parameter {k + 1} is {p.name!r}, the doc says {pname!r}")
        elif default and p.default is inspect.Parameter.empty:
            problems.append(f"{name}: {pname} has no default, the doc gives {default}")
        elif not default and p.default is not inspect.Parameter.empty:
            problems.append(f"{name}: {pname} has a default ({p.default!r}) the doc omits")
        elif default:
            try:
                value = ast.literal_eval(default)
            except (ValueError, SyntaxError):
                continue
            if value != p.default:
                problems.append(f"{name}: {pname} defaults to {p.default!r}, the doc says {default}")
    rest = [p for p in real[len(stated):] if p.kind not in (p.VAR_POSITIONAL, p.VAR_KEYWORD)]
    if rest and not more:
        problems.append(f"{name}: parameters {[p.name for p in rest]} are not in the doc")
    elif more and any(p.default is inspect.Parameter.empty for p in rest):
        problems.append(f"{name}: '...' hides required parameters {[p.name for p in rest]}")
    return problems


def test_parser_reads_the_format():
    doc = ("Use `icrcage.a.f(x, y=2, ...)` and `icrcage.b`.\n```\n"
           "from icrcage.c import d, e\nicrcage.g.h(p, q=(1, 2)) -> int   # note\nres.x\n```\n")
    assert references(doc) == [("icrcage.a.f", "x, y=2, ..."), ("icrcage.b", None),
                               ("icrcage.c.d", None), ("icrcage.c.e", None),
                               ("icrcage.g.h", "p, q=(1, 2)")]


def test_signature_check_finds_each_kind_of_mistake():
    def f(a, b, c=1, d=None):
        pass

    assert signature_problems("f", f, "a, b, c=1, d=None") == []
    assert signature_problems("f", f, "a, b, ...") == []
    assert signature_problems("f", f, "a, b: (n, 3) float, c=1, ...") == []
    assert "parameter 2 is 'b'" in signature_problems("f", f, "a, c, ...")[0]  # order
    assert "not in the doc" in signature_problems("f", f, "a, b")[0]
    assert "defaults to 1" in signature_problems("f", f, "a, b, c=2, ...")[0]
    assert "has no default" in signature_problems("f", f, "a, b=3, ...")[0]
    assert "hides required" in signature_problems("f", f, "a, ...")[0]
    assert "no parameter 'e'" in signature_problems("f", f, "a, b, c=1, d=None, e")[0]


def test_the_contract_lists_names():
    refs = references(DOC.read_text())
    assert len(refs) >= 20 and sum(p is not None for _, p in refs) >= 10


@pytest.mark.parametrize("name,params", references(DOC.read_text()),
                         ids=lambda v: v if isinstance(v, str) and v.startswith("icrcage") else "")
def test_documented_name_imports_and_signature_holds(name, params):
    obj = resolve(name)
    if params is not None:
        assert callable(obj), f"{name}: the doc gives it parameters but it is not callable"
        assert signature_problems(name, obj, params) == []


def command_lines(doc: str) -> list[str]:
    """Every code span of ``doc`` that is an ``icrcage <stage> ...`` command line (a Markdown
    table's ``\\|`` read as ``|``)."""
    spans = re.findall(r"`([^`]+)`", re.sub(r"```.*?```", "", doc, flags=re.S))
    return [" ".join(s.replace("\\|", "|").split()) for s in spans
            if re.match(r"icrcage [a-z]", s)]


def stage_help(stage: str) -> str:
    from icrcage import cli

    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        rc = cli.main([stage, "--help"])
    assert rc == 0, err.getvalue()
    return out.getvalue() + err.getvalue()


def test_the_contract_shows_command_lines():
    assert len(command_lines(DOC.read_text())) >= 8


@pytest.mark.parametrize("command", command_lines(DOC.read_text()))
def test_documented_command_line_is_the_stage_cli(command):
    from icrcage import cli

    words = command.split()
    stage = words[1]
    assert stage in cli.STAGES, f"{command}: no stage {stage!r} (stages: {', '.join(cli.STAGES)})"
    text = stage_help(stage)
    options = set(re.findall(r"--[a-z][\w-]*", command))
    missing = sorted(o for o in options if o not in text)
    assert not missing, f"{command}: {stage} --help has no {missing}"
    if len(words) > 2 and re.fullmatch(r"[a-z]+(\|[a-z]+)+", words[2]):  # sub-commands a|b|c
        subs = [w for w in words[2].split("|") if not re.search(rf"\b{w}\b", text)]
        assert not subs, f"{command}: {stage} --help shows no {subs}"
