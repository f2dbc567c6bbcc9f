"""The order and grouping of this very run (tests/conftest.py): a module fixture's tests form one xdist group,
every unit's tests are adjacent, and the units come longest first."""

from __future__ import annotations

import itertools
import json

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


def test_the_profile_adds_up_per_module(tmp_path) -> None:
    """RTCPY_PROFILE's lines (tests/conftest.py) summed per module by tests/profile.py: CPU = own + children,
    idle = wall - CPU (never below 0), every worker's file read, a foreign line skipped."""
    from .profile import load, per_module, table

    lines = [
        {"id": "tests/a.py::t1", "wall": 2.0, "self": 0.5, "children": 1.0},
        {"id": "tests/a.py::t2[x]", "wall": 0.1, "self": 0.2, "children": 0.0},
    ]
    (tmp_path / "gw0.jsonl").write_text("\n".join(json.dumps(x) for x in lines) + "\n")
    (tmp_path / "gw1.jsonl").write_text(json.dumps({"id": "tests/b.py::t", "wall": 1, "self": 1, "children": 0})
                                        + "\n" + json.dumps({"other": 1}) + "\n")  # fmt: skip
    modules = per_module(load(tmp_path))
    assert modules["tests/a.py"] == pytest.approx({"tests": 2, "wall": 2.1, "self": 0.7, "children": 1.0,
                                                   "cpu": 1.7, "idle": 0.4})  # fmt: skip
    assert modules["tests/b.py"]["idle"] == 0.0 and table(modules).splitlines()[1].startswith("tests/a.py")
