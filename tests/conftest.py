import functools

import pytest

import musclepipe as mp


@functools.lru_cache(maxsize=None)
def _run(model, frequency, load=0.0, duration=None, overrides=(), **kw):
    return mp.simulate(model, frequency, load, duration, dict(overrides), **kw)


@pytest.fixture(scope="session")
def run():
    """Cached simulate(): overrides as a tuple of (name, value) pairs."""
    return _run
