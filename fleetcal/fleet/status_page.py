"""What a status query asks for: the snapshot, a page of its robots, or the shard's summary.

Pure: the coordinator's zenoh queryable (``offset=N;limit=M``) and its HTTP page
(``?offset=N&limit=M``) read the same parameters, and a request that cannot mean one thing
(a repeated, unknown or non-integer parameter, a negative offset, a limit below 1) is refused
with why, instead of being served as something it did not ask for.
"""

from __future__ import annotations

KNOWN = ("offset", "limit", "robots")


class RefusedPageError(ValueError):
    """A status request that cannot mean one thing; the message says why."""


def parse_page(params: str, page_max: int) -> tuple[int, int] | str | None:
    """(offset, limit) for a page (limit at most page_max: the answer says what it served),
    "summary" for ``robots=0``, None for the whole snapshot; RefusedPageError otherwise."""
    pairs = [p.split("=", 1) for p in params.split(";") if p]
    kv = {pair[0]: (pair[1] if len(pair) == 2 else "") for pair in pairs}
    if len(kv) != len(pairs):
        raise RefusedPageError("a parameter is repeated: a page is one offset and one limit")
    unknown = sorted(set(kv) - set(KNOWN))
    if unknown:
        names = ", ".join(unknown)
        why = f"unknown parameter(s) {names}: the status takes offset, limit and robots=0"
        raise RefusedPageError(why)
    if "robots" in kv:
        if kv["robots"] != "0":
            raise RefusedPageError("robots takes 0 (the shard's summary)")
        if len(kv) > 1:
            raise RefusedPageError("robots=0 comes alone")
        return "summary"
    if not kv:
        return None
    raw = (kv.get("offset", "0"), kv.get("limit", str(page_max)))
    if not all(v.isascii() and v.isdigit() and len(v) <= 12 for v in raw):
        raise RefusedPageError(
            "offset and limit are whole numbers (0, 1, ...) of at most 12 digits"
        )
    offset, limit = int(raw[0]), int(raw[1])
    if limit < 1:
        raise RefusedPageError(f"limit is 1 or more (a page holds at most {page_max})")
    return offset, min(limit, page_max)
