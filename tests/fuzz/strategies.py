"""Generators shared by the fuzz tests: hostile scalars, documents mutated one field at a time,
text mutated one edit at a time, paths that try to leave their folder."""

from __future__ import annotations

import copy
import re
from typing import Any

from hypothesis import strategies as st

# Values that a field of any type may be replaced with: wrong types, edges and non-finite
# numbers, text that looks like a path, a number or YAML.
NASTY_TEXT = st.sampled_from(
    [
        "",
        " ",
        "0",
        "-1",
        "1e400",
        "nan",
        ".inf",
        "true",
        "null",
        "~",
        "../x",
        "../../etc/passwd",
        "/etc/passwd",
        "a/../../b",
        "C:\\x",
        "x\x00y",
        "é",
        "\u202e",
        "a" * 300,
        "*x",
        "&x",
        "!tag",
        "{",
        "[",
        "- a",
        "a: b",
        "'",
        '"',
        "#",
    ]
)
SCALARS = st.one_of(
    st.none(),
    st.booleans(),
    st.integers(),
    st.integers(min_value=-(2**70), max_value=2**70),
    st.floats(allow_nan=True, allow_infinity=True),
    st.text(max_size=40),
    NASTY_TEXT,
)
NASTY = st.recursive(
    SCALARS,
    lambda inner: st.one_of(
        st.lists(inner, max_size=4),
        st.dictionaries(st.text(max_size=8) | NASTY_TEXT, inner, max_size=4),
    ),
    max_leaves=8,
)

Path_ = tuple[Any, ...]


def leaf_paths(doc: Any, prefix: Path_ = ()) -> list[Path_]:
    """Every path (keys and indexes) into a plain document, containers included."""
    out: list[Path_] = [prefix] if prefix else []
    if isinstance(doc, dict):
        for k, v in doc.items():
            out += leaf_paths(v, (*prefix, k))
    elif isinstance(doc, list):
        for i, v in enumerate(doc):
            out += leaf_paths(v, (*prefix, i))
    return out


def _parent(doc: Any, path: Path_) -> Any:
    for key in path[:-1]:
        doc = doc[key]
    return doc


@st.composite
def mutated(draw: st.DrawFn, base: Any) -> tuple[Any, Path_, str]:
    """``base`` with one field replaced, removed, or given a sibling: (document, path of the
    field replaced, removed or added, what was done)."""
    doc = copy.deepcopy(base)
    paths = leaf_paths(doc)
    path = draw(st.sampled_from(paths))
    parent = _parent(doc, path)
    op = draw(st.sampled_from(["replace", "replace", "replace", "delete", "add"]))
    if op == "replace":
        parent[path[-1]] = draw(NASTY)
    elif op == "delete":
        del parent[path[-1]]
    elif isinstance(parent, dict):  # the path returned is the new entry's
        key = draw(st.text(min_size=1, max_size=10).filter(lambda k: k not in parent))
        parent[key] = draw(NASTY)
        path = (*path[:-1], key)
    else:
        parent.append(draw(NASTY))
        path = (*path[:-1], len(parent) - 1)
    return doc, path, op


# One edit of a YAML text: the things people (and broken editors, and attackers) do to files.
YAML_SNIPPETS = st.sampled_from(
    [
        "&a ",
        "*a",
        "!!python/object:os.system ",
        "!!binary ",
        "!foo ",
        "!!timestamp ",
        "!!set ",
        "? ",
        "<<: ",
        "{",
        "}",
        "[",
        "]",
        ":",
        "- ",
        "\t",
        "'",
        '"',
        "%YAML 1.1\n",
        "---\n",
        "...\n",
        "\x00",
        "\ufeff",
        "\r",
        "#",
        "|\n",
        ">-\n",
    ]
)


@st.composite
def mutated_text(draw: st.DrawFn, text: str) -> str:
    """``text`` with one to three edits: characters inserted, deleted or replaced; lines dropped,
    repeated or swapped; YAML syntax inserted."""
    for _ in range(draw(st.integers(1, 3))):
        lines = text.split("\n")
        op = draw(st.sampled_from(["insert", "delete", "drop_line", "dup_line", "swap", "snippet"]))
        if op in ("drop_line", "dup_line", "swap") and len(lines) > 1:
            i = draw(st.integers(0, len(lines) - 1))
            j = draw(st.integers(0, len(lines) - 1))
            if op == "drop_line":
                del lines[i]
            elif op == "dup_line":
                lines.insert(i, lines[i])
            else:
                lines[i], lines[j] = lines[j], lines[i]
            text = "\n".join(lines)
            continue
        at = draw(st.integers(0, len(text)))
        if op == "delete":
            n = draw(st.integers(1, 8))
            text = text[:at] + text[at + n :]
        elif op == "snippet":
            text = text[:at] + draw(YAML_SNIPPETS) + text[at:]
        else:
            text = text[:at] + draw(st.text(min_size=1, max_size=6)) + text[at:]
    return text


# Paths that try to leave the folder they are resolved against, and some that do not.
_SEGMENT = st.sampled_from(["a", "golden", "parts", "x.ply", ".", "..", "...", "b c", ".hidden"])
ESCAPING = st.one_of(
    st.lists(_SEGMENT, min_size=0, max_size=3).map(lambda s: "/".join(["..", *s])),
    st.lists(_SEGMENT, min_size=1, max_size=4).map(lambda s: "/".join([*s, "..", "..", ".."])),
    st.lists(_SEGMENT, min_size=0, max_size=3).map(lambda s: "/" + "/".join(s)),
    st.sampled_from(["/", "//srv/x", "/etc/passwd", "../", "a/../..", "./../x", "~/../../x"]),
)
INSIDE = st.lists(
    st.sampled_from(["a", "golden", "parts", "x.ply", "b c", "v1"]), min_size=1, max_size=4
).map("/".join)

# One line of an error report: optional "line N: ", then a field path, then what is wrong.
FIELD_PATH = r"[A-Za-z_][\w]*(?:\[\d+\])?(?:\.[\w]+|\[\d+\])*"
ERROR_LINE = re.compile(rf"^(?:line \d+: )?(?:{FIELD_PATH}: \S.*|\S.*)$", re.DOTALL)


def field_name(path: Path_) -> str:
    """The schema's name of a path, as its errors spell it: ``captures[2].roi.x_px``."""
    out = ""
    for key in path:
        out += f"[{key}]" if isinstance(key, int) else (f".{key}" if out else str(key))
    return out
