"""Suite-wide collection order: the modules that hold a slow test run first.

``make test`` runs the suite on two xdist workers, one module per worker at a time (``--dist
loadfile``, so a module's fixtures are built once). Starting the few long pipeline modules first keeps
one worker from being left with a 4-minute module at the end while the other sits idle.
"""

from __future__ import annotations

import pytest


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    """Stable sort: items of modules with a ``slow`` test first, in their collected order otherwise."""
    slow_modules = {item.module.__name__ for item in items if item.get_closest_marker("slow") is not None
                    and getattr(item, "module", None) is not None}
    items.sort(key=lambda item: getattr(item, "module", None) is None or item.module.__name__ not in slow_modules)
