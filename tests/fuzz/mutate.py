"""Hypothesis strategies that damage a valid file the ways files get damaged: cut short (a copy interrupted), bits
flipped (a bad card), a span overwritten, removed or inserted; and, for YAML and CSV, a field given a wrong value
or removed (a user's typo). The number of cases per target is FUZZ_EXAMPLES (env AUVPOST_FUZZ_EXAMPLES)."""

from __future__ import annotations

import os

import yaml
from hypothesis import HealthCheck, settings
from hypothesis import strategies as st

FUZZ_EXAMPLES = int(os.environ.get("AUVPOST_FUZZ_EXAMPLES", "40"))
fuzz_settings = settings(max_examples=FUZZ_EXAMPLES, deadline=None, derandomize=True,
                         suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])


@st.composite
def damaged(draw, data: bytes) -> bytes:
    """A damaged copy of data."""
    n = len(data)
    kind = draw(st.sampled_from(["truncate", "flip", "overwrite", "delete", "insert"]))
    if kind == "truncate":
        return data[: draw(st.integers(0, n - 1))]
    buf = bytearray(data)
    if kind == "flip":
        for pos in draw(st.lists(st.integers(0, n - 1), min_size=1, max_size=8)):
            buf[pos] ^= 1 << draw(st.integers(0, 7))
        return bytes(buf)
    start = draw(st.integers(0, n - 1))
    length = draw(st.integers(1, 64))
    if kind == "overwrite":
        buf[start:start + length] = draw(st.binary(min_size=length, max_size=length))
    elif kind == "delete":
        del buf[start:start + length]
    else:
        buf[start:start] = draw(st.binary(min_size=1, max_size=length))
    return bytes(buf)


_values = st.one_of(st.none(), st.booleans(), st.integers(-10**12, 10**12), st.floats(allow_nan=True, allow_infinity=True),
                    st.text(max_size=12), st.lists(st.floats(allow_nan=True), max_size=5),
                    st.lists(st.integers(-5, 5), max_size=20), st.dictionaries(st.text(max_size=4), st.integers(), max_size=3))


def _paths(node, prefix=()):
    yield prefix
    if isinstance(node, dict):
        for k, v in node.items():
            yield from _paths(v, prefix + (k,))
    elif isinstance(node, list):
        for i, v in enumerate(node):
            yield from _paths(v, prefix + (i,))


@st.composite
def edited(draw, document: object) -> object:
    """The parsed document with one to three of its fields (or sub-trees) replaced by a wrong value, or removed."""
    import copy

    doc = copy.deepcopy(document)
    for _ in range(draw(st.integers(1, 3))):
        paths = [p for p in _paths(doc) if p]
        if not paths:
            return draw(_values)
        path = draw(st.sampled_from(paths))
        parent = doc
        for key in path[:-1]:
            parent = parent[key]
        if draw(st.booleans()):
            parent[path[-1]] = draw(_values)
        elif isinstance(parent, dict):
            del parent[path[-1]]
        else:
            parent.pop(path[-1])
    return doc


def yaml_cases(text: str):
    """Damaged bytes or edited fields of a YAML text, as text (bytes decoded leniently, as a user's editor would)."""
    return st.one_of(damaged(text.encode()).map(lambda b: b.decode("utf-8", "replace")),
                     edited(yaml.safe_load(text)).map(lambda d: yaml.safe_dump(d, allow_unicode=True)))
