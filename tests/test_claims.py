"""SPEC §9's quantitative statements, each a named check (musclepipe.analysis.claims) with a tolerance.

Each claim reads its runs from the session's swept dataset (tests/conftest.py). Every claim must pass except the ones in KNOWN_FAILURES, which must still fail for the stated
reason: if one starts passing, the ledger (and the README) are out of date.
"""

import pytest

from musclepipe.analysis.claims import CLAIMS, KNOWN_FAILURES


@pytest.mark.parametrize("claim", CLAIMS, ids=lambda c: c.name)
def test_claim(claim, source):
    v = claim.check(source)
    if claim.name in KNOWN_FAILURES:
        assert not v.passed, f"{claim.name} now passes ({v.measured}); update KNOWN_FAILURES"
    else:
        assert v.passed, f"{claim.name}: measured {v.measured}, expected {v.expected} ({v.tolerance})"


def test_known_failures_are_claims():
    assert set(KNOWN_FAILURES) <= {c.name for c in CLAIMS}
