"""Shared test set-up: the `slow` marker and the lab's recordings, which ship with cgda (cgda.datasets)."""

from __future__ import annotations

from pathlib import Path

import pytest

from cgda import datasets


def pytest_addoption(parser: pytest.Parser) -> None:
    parser.addoption("--runslow", action="store_true", help="also run the slow simulation tests (CI does)")
    parser.addoption(
        "--teleport",
        action="store_true",
        help="run each physics test with the teleport mutant (tests/mutants/teleport.py) in place of the physics: "
        "each must fail (CI does, with -m physics)",
    )


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    if config.getoption("--teleport"):
        mutated = pytest.mark.xfail(strict=True, reason="a physics test must fail when the physics teleports")
        for item in items:
            if "physics" in item.keywords:
                item.add_marker(mutated)
    if config.getoption("--runslow"):
        return
    skip = pytest.mark.skip(reason="slow simulation test: run with --runslow")
    for item in items:
        if "slow" in item.keywords:
            item.add_marker(skip)


@pytest.fixture(autouse=True)
def _teleport_mutant(request: pytest.FixtureRequest, monkeypatch: pytest.MonkeyPatch) -> None:
    """With --teleport, a physics test runs against the teleport mutant (tests/mutants/teleport.py)."""
    if request.config.getoption("--teleport") and "physics" in request.keywords:
        from mutants import teleport

        teleport.install(monkeypatch)


@pytest.fixture(scope="session")
def icra2018() -> Path:
    """The lab's ICRA 2018 recordings, as cgda ships them: always there, so the tests on them always run."""
    return datasets.path("icra2018")


@pytest.fixture
def registered():
    """Registries and imported modules as they were before the test: its plugins' stages and modules go."""
    import sys

    from cgda import stages

    before = {kind: dict(registry) for kind, registry in stages.STAGES.items()}
    modules = set(sys.modules)
    yield
    for kind, registry in stages.STAGES.items():
        registry.clear()
        registry.update(before[kind])
    # Only the plugins' own modules go: a library's module imported during the test (numpy.fft) cannot be
    # imported twice in one process, and the project's own are no plugin.
    kept = (sys.prefix, sys.base_prefix, str(Path(__file__).resolve().parents[1]))
    for name in set(sys.modules) - modules:
        if not (getattr(sys.modules[name], "__file__", None) or sys.prefix).startswith(kept):
            del sys.modules[name]
