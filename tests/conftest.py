from __future__ import annotations

import os
from collections.abc import Callable, Coroutine
from pathlib import Path
from typing import Any

import pytest

import rtcpy

ROOT = Path(__file__).resolve().parent.parent
FIXTURES = ROOT.parent / "shared" / "fixtures"


@pytest.fixture
def vrun() -> Callable[[Coroutine[Any, Any, Any]], Any]:
    """Run a coroutine on a fresh virtual clock."""
    return lambda coro: rtcpy.run(coro, clock="virtual")


@pytest.fixture(autouse=True)
def _control_dir(tmp_path_factory: pytest.TempPathFactory, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("RTCPY_CONTROL_DIR", str(tmp_path_factory.mktemp("ctl")))


def fixture_path(*parts: str) -> Path:
    p = FIXTURES.joinpath(*parts)
    if not p.exists():
        if os.environ.get("CI"):  # CI lays shared/ beside the clone: a missing fixture is a failure there
            pytest.fail(f"shared fixture {p} is missing")
        pytest.skip(f"shared fixture {p} is not laid out here")
    return p
