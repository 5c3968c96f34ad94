"""``--param key=value``: read as a TOML value when it is one, else kept as text.

:func:`laminate.loading.parse_param` reads plain integers and booleans itself (no TOML
parser to import for ``--param n=100``); these tests hold it to ``tomllib``'s answer
for every value, those and all others.
"""

from __future__ import annotations

import math
import tomllib

from hypothesis import given, settings
from hypothesis import strategies as st

from laminate.loading import parse_param


def _toml(value: str) -> object:
    try:
        return tomllib.loads(f"v = {value}")["v"]
    except tomllib.TOMLDecodeError:
        return value


def _same(a: object, b: object) -> bool:
    if type(a) is not type(b):
        return False
    return a == b or (isinstance(a, float) and math.isnan(a) and math.isnan(b))


EDGES = ["0", "+0", "-0", "00", "007", "100", "-5", "+12", "1_000", "1.5", "true", "false", "True", "", "+", "-",
         "+-1", "\u0663", "\u00b2", "1e3", "inf", "nan", "0x1f", " 5", "5 ", "'a'", "[1, 2]", "9" * 40, "true ",
         "1\nw = 3"]


def test_parse_param_reads_edge_values_as_toml_does():
    for value in EDGES:
        key, got = parse_param(f"k={value}")
        assert key == "k"
        assert _same(got, _toml(value)), (value, got)


@settings(max_examples=500, deadline=None)
@given(st.text(alphabet="0123456789+-_.eExtrufals \u00b2\u0663", max_size=10))
def test_parse_param_reads_any_value_as_toml_does(value):
    assert _same(parse_param(f"k={value}")[1], _toml(value))
