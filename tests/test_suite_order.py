"""The order and grouping of this very run (tests/conftest.py): a module fixture's tests form one xdist group,
every unit's tests are adjacent, and the units come longest first."""

from __future__ import annotations

import itertools

import pytest

from .conftest import UNIT_COSTS, _group_key, _shared_group


def test_the_tests_of_a_module_fixture_are_one_group(request: pytest.FixtureRequest) -> None:
    items = request.session.items
    for item in items:
        group = _shared_group(item)
        if group is not None:
            assert group in {m.args[0] for m in item.iter_markers("xdist_group")}, item.nodeid
    split = [i for i in items if i.nodeid.startswith("tests/corba/test_avoid_split.py::")]
    assert len({_group_key(i) for i in split}) <= 1  # its module fixture starts both runs at once


def test_each_unit_is_adjacent_and_the_units_come_longest_first(request: pytest.FixtureRequest) -> None:
    items = request.session.items
    keys = [_group_key(i) for i in items]
    order = [k for k, _ in itertools.groupby(keys)]
    assert len(order) == len(set(keys))  # a unit's tests are adjacent
    cost = request.config.stash[UNIT_COSTS]
    assert all(k in cost for k in order)
    costs = [cost[k] for k in order]
    assert costs == sorted(costs, reverse=True)
