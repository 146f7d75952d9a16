"""Suite-wide collection order: the modules that hold a slow test run first.

``make test`` runs the suite on two xdist workers, one module per worker at a time (``--dist
loadfile``, so a module's fixtures are built once). Starting the few long pipeline modules first keeps
one worker from being left with a 4-minute module at the end while the other sits idle.
"""

from __future__ import annotations

import pytest


def _module(item: pytest.Item) -> str | None:
    """The dotted name of the item's test module (None for items outside one)."""
    module = getattr(item, "module", None)
    return module.__name__ if module is not None else None


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    """Stable sort: items of modules with a ``slow`` test first, in their collected order otherwise."""
    slow = {_module(item) for item in items if item.get_closest_marker("slow") is not None} - {None}
    items.sort(key=lambda item: _module(item) not in slow)
