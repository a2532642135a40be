"""Shared fixtures. The smoke worlds' cache is one per test session (``smoke_cache``: a
fresh pytest temporary folder, whatever the checkout's ``data/cache`` holds), generated on
first use and shared by every test that only reads the smoke worlds; a test of generation
itself, of a world it damages, or of a check that must stop before any work keeps its own
(``smoke_config``'s default, ``<tmp>/cache``)."""

import pytest

from tests import helpers


@pytest.fixture(scope="session", autouse=True)
def smoke_cache(tmp_path_factory):
    """The session's smoke-world cache (``tests.helpers.smoke_cache()`` outside fixtures)."""
    helpers.SMOKE_CACHE = tmp_path_factory.mktemp("smoke_cache", numbered=False)
    return helpers.SMOKE_CACHE
