"""``params.check_number``, the one check behind every declared field: each bound kind
at its edge (``gt``/``lt`` refuse the bound itself, ``ge``/``le`` take it), NaN, the
infinities, booleans and non-numbers refused, whole numbers kept whole, and the refusal's
one line naming the field, the value and what is allowed (the project's rule for bad
input), made only when it refuses."""

from __future__ import annotations

import math

import pytest

from hapticlab.errors import ParameterError
from hapticlab.params import check_number


@pytest.mark.parametrize(("key", "inside", "edge_ok"), [
    ("gt", 1.5, False), ("ge", 1.5, True), ("lt", 0.5, False), ("le", 0.5, True)])
def test_each_bound_at_its_edge(key, inside, edge_ok):
    meta = {key: 1.0}
    assert check_number("f.x", inside, meta) == inside
    if edge_ok:
        assert check_number("f.x", 1.0, meta) == 1.0
    else:
        with pytest.raises(ParameterError):
            check_number("f.x", 1.0, meta)
    outside = 0.5 if key in ("gt", "ge") else 1.5
    with pytest.raises(ParameterError):
        check_number("f.x", outside, meta)


def test_the_refusal_is_one_line_naming_field_value_and_range():
    meta = {"unit": "N/m", "ge": 0.0, "lt": 10.0}
    with pytest.raises(ParameterError) as err:
        check_number("environment.objects[0].stiffness", 12.5, meta)
    assert str(err.value) == ("environment.objects[0].stiffness = 12.5 is not allowed: must be "
                              "a finite number >= 0 and < 10 (N/m)")
    with pytest.raises(ParameterError) as err:
        check_number("simulation.substeps", 2.5, {"integer": True, "ge": 1})
    assert str(err.value) == ("simulation.substeps = 2.5 is not allowed: must be a whole "
                              "number >= 1")


@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf, True, "3", None])
def test_not_a_finite_number_is_refused(bad):
    with pytest.raises(ParameterError, match="is not allowed: must be a finite number"):
        check_number("f.x", bad, {})


def test_infinity_where_allowed_and_whole_numbers_kept_whole():
    assert check_number("f.t", math.inf, {"finite": False, "ge": 0.0}) == math.inf
    with pytest.raises(ParameterError):
        check_number("f.t", math.nan, {"finite": False})
    n = check_number("f.n", 4.0, {"integer": True})
    assert n == 4 and isinstance(n, int)
    x = check_number("f.x", 4, {})
    assert x == 4.0 and isinstance(x, float)


def test_a_dimensionless_field_names_no_unit():
    with pytest.raises(ParameterError) as err:
        check_number("controller.duty_limit", 2.0, {"unit": "1", "le": 1.0})
    assert str(err.value) == ("controller.duty_limit = 2.0 is not allowed: must be a finite "
                              "number <= 1")
