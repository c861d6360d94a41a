"""A status request means one thing or is refused with why: the zenoh queryable and the
HTTP page read the same parameters (plain data, no coordinator)."""

import re

import pytest

from fleetcal.fleet.status_page import RefusedPageError, parse_page


@pytest.mark.parametrize(
    ("params", "want"),
    [
        ("", None),
        ("robots=0", "summary"),
        ("offset=1400;limit=500", (1400, 500)),
        ("offset=3", (3, 500)),
        ("limit=20", (0, 20)),
        ("limit=100000", (0, 500)),  # a page holds at most 500: the answer says so
    ],
)
def test_pages_the_snapshot_and_the_summary(params, want):
    assert parse_page(params, 500) == want


@pytest.mark.parametrize(
    ("params", "why"),
    [
        ("offset=abc", "whole numbers"),
        ("limit=0", "limit is 1 or more"),
        ("limit=-1", "whole numbers"),
        ("offset=-2", "whole numbers"),
        ("offset=1;offset=2", "repeated"),
        ("ofset=1", "unknown parameter(s) ofset"),
        ("robots=1", "robots takes 0"),
        ("offset=1234567890123456", "at most 12 digits"),
        ("offset=+5", "whole numbers"),
        ("limit=1_000", "whole numbers"),
        ("robots=0;limit=3", "robots=0 comes alone"),
    ],
)
def test_a_request_that_cannot_mean_one_thing_is_refused(params, why):
    with pytest.raises(RefusedPageError, match=re.escape(why)):
        parse_page(params, 500)
