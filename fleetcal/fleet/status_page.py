"""What a status query asks for: the snapshot, a page of its robots, or the shard's summary.

Pure: the coordinator's zenoh queryable (``offset=N;limit=M``) and its HTTP page
(``?offset=N&limit=M``) read the same parameters, and a request that cannot mean one thing
(a repeated, unknown or non-integer parameter, a negative offset, a limit below 1) is refused
with why, instead of being served as something it did not ask for.
"""

from __future__ import annotations

KNOWN = ("offset", "limit", "robots")


def parse_page(params: str, page_max: int) -> tuple[int, int] | str | None:
    """(offset, limit) for a page (limit at most page_max: the answer says what it served),
    "summary" for ``robots=0``, None for the whole snapshot, or why the request is refused
    (a sentence, which is never "summary")."""
    pairs = [p.split("=", 1) for p in params.split(";") if p]
    kv = {pair[0]: (pair[1] if len(pair) == 2 else "") for pair in pairs}
    if len(kv) != len(pairs):
        return "a parameter is repeated: a page is one offset and one limit"
    unknown = sorted(set(kv) - set(KNOWN))
    if unknown:
        names = ", ".join(unknown)
        return f"unknown parameter(s) {names}: the status takes offset, limit and robots=0"
    if "robots" in kv:
        return "summary" if kv["robots"] == "0" and len(kv) == 1 else "robots=0 comes alone"
    if not kv:
        return None
    try:
        offset = int(kv.get("offset", "0")[:12])
        limit = int(kv.get("limit", str(page_max))[:12])
    except ValueError:
        return "offset and limit are whole numbers"
    if offset < 0 or limit < 1:
        return f"offset is 0 or more and limit 1 or more (a page holds at most {page_max})"
    return offset, min(limit, page_max)
