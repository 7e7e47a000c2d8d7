"""IEC 60063 tables and the look-ups over them."""
import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from pendulab.circuits import eseries
from pendulab.circuits.eseries import (
    CAPACITOR_SERIES,
    RESISTOR_SERIES,
    SERIES,
    check_range,
    check_series,
    is_member,
    nearest,
    series_step,
    series_values,
)


@pytest.mark.parametrize("name", list(SERIES), ids=list(SERIES))
def test_table_length_and_order(name):
    values = SERIES[name]
    assert len(values) == int(name[1:])
    assert list(values) == sorted(values)
    assert values[0] == 1.0 and values[-1] < 10.0


@pytest.mark.parametrize(
    "coarse, fine", [("E6", "E12"), ("E12", "E24"), ("E48", "E96"), ("E96", "E192")],
    ids=["E6<E12", "E12<E24", "E48<E96", "E96<E192"],
)
def test_each_series_is_every_other_value_of_the_next(coarse, fine):
    assert SERIES[coarse] == SERIES[fine][::2]


# The published tables depart from round(10**(i/N)) at exactly these values.
QUIRKS = {
    "E6": {3.3: 3.2, 4.7: 4.6},
    "E12": {2.7: 2.6, 3.3: 3.2, 3.9: 3.8, 4.7: 4.6, 8.2: 8.3},
    "E24": {2.7: 2.6, 3.0: 2.9, 3.3: 3.2, 3.6: 3.5, 3.9: 3.8, 4.3: 4.2, 4.7: 4.6, 8.2: 8.3},
    "E48": {},
    "E96": {},
    "E192": {9.2: 9.19},
}


@pytest.mark.parametrize("name", list(SERIES), ids=list(SERIES))
def test_published_values_differ_from_the_formula_only_at_known_quirks(name):
    n = len(SERIES[name])
    digits = 1 if n <= 24 else 2
    formula = [round(10 ** (i / n), digits) for i in range(n)]
    differ = {v: f for v, f in zip(SERIES[name], formula) if not math.isclose(v, f)}
    assert differ == QUIRKS[name]


def test_spot_values():
    assert 9.76 in SERIES["E96"] and 9.81 not in SERIES["E96"]
    assert SERIES["E48"][-1] == 9.53
    assert SERIES["E24"][-1] == 9.1


def test_series_values_inclusive_range():
    v = series_values("E96", 1e3, 1e6)
    assert v[0] == 1e3 and v[-1] == 1e6
    assert len(v) == 3 * 96 + 1
    assert series_values("E6", 1e-9, 10e-6, "capacitor")[:3] == (1e-9, 1.5e-9, 2.2e-9)


def test_values_are_the_typed_doubles():
    assert 97.6e3 in series_values("E96", 90e3, 100e3)
    assert 0.27e-6 in series_values("E12", 0.2e-6, 0.3e-6)


def test_step():
    assert series_step("E96") == pytest.approx(10 ** (1 / 96) - 1)
    assert series_step("e12") == pytest.approx(0.2115, abs=1e-4)


def test_nearest_and_membership():
    assert nearest(98.1e3, "E96") == 97.6e3
    assert nearest(1.289e6, "E96", 1e3, 1e6) == 1e6
    assert is_member(10.5e3, "E96") and not is_member(10.5e3, "E24")
    assert is_member(4.7e-9, "E6")


def test_allowed_series_per_part():
    assert RESISTOR_SERIES == ("E12", "E24", "E48", "E96", "E192")
    assert CAPACITOR_SERIES == ("E6", "E12")


BAD = [
    (lambda: check_series("series", "E7"), "series must be an E-series, one of E6, E12, E24, E48, E96, E192"),
    (lambda: check_series("series", "E6", "resistor"), "resistor series, one of E12, E24, E48, E96, E192"),
    (lambda: check_series("c_series", "E96", "capacitor"), "c_series must be a capacitor series, one of E6, E12"),
    (lambda: check_series("series", 96), "one of E6"),
    (lambda: check_range("r_range", (1e6, 1e3), "ohm"), "r_range must have lo <= hi"),
    (lambda: check_range("r_range", (-1, 1e3), "ohm"), r"r_range\[0\] must be a positive"),
    (lambda: check_range("r_range", 5, "ohm"), "r_range must be a pair"),
    (lambda: series_values("E12", 1.01e3, 1.1e3), "no E12 value lies in"),
    (lambda: nearest(-1.0, "E96"), "value must be a positive"),
]


@pytest.mark.parametrize(
    "call, message", BAD,
    ids=["unknown", "E6-resistor", "E96-capacitor", "not-a-string", "reversed-range",
         "negative-range", "not-a-pair", "empty-range", "negative-value"],
)
def test_bad_input(call, message):
    with pytest.raises(ValueError, match=message):
        call()


@settings(max_examples=60, deadline=None)
@given(
    value=st.floats(1.2e3, 0.9e6),
    series=st.sampled_from(list(SERIES)),
)
def test_nearest_is_a_member_within_a_step(value, series):
    n = nearest(value, series, 1e3, 1e6)
    assert is_member(n, series)
    assert 1e3 <= n <= 1e6
    assert abs(math.log(n / value)) <= math.log(1 + series_step(series))


@settings(max_examples=40, deadline=None)
@given(
    lo=st.floats(1e-9, 1e6), span=st.floats(1.0, 1e4), series=st.sampled_from(list(SERIES)),
)
def test_series_values_are_members_inside_the_range(lo, span, series):
    hi = lo * span
    try:
        values = series_values(series, lo, hi)
    except ValueError as exc:
        assert "no " in str(exc)
        return
    assert all(lo * (1 - 1e-9) <= v <= hi * (1 + 1e-9) for v in values)
    assert all(is_member(v, series) for v in values)
    # consecutive values never further apart than the series' coarsest gap
    gaps = [b / a for a, b in zip(values, values[1:])]
    assert all(g <= (1 + series_step(series)) * 1.12 for g in gaps)
    assert eseries.nearest(math.sqrt(lo * hi), series, lo, hi) in values
