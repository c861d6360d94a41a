"""Rate-limited reporting of rejected input and side-service failures (pure: no I/O).

A stranger can send a million bad samples a second; logging each one would turn the daemon's
log into the attack's amplifier. Every rejection is counted, and :class:`ReportLimiter` lets
the first occurrence of each reason through at once, with the offending key and a short
detail, then at most one line per reason per ``interval_s``, carrying how many were suppressed
since the last line.
"""

from __future__ import annotations

from dataclasses import dataclass

#: Longest echoed key or detail: an attacker picks these strings, so they are cut short.
MAX_ECHO = 120


def clip(text: object, limit: int = MAX_ECHO) -> str:
    """``repr``-safe, bounded echo of attacker-chosen text."""
    s = text if isinstance(text, str) else repr(text)
    s = s.encode("unicode_escape", "replace").decode("ascii", "replace")
    return s if len(s) <= limit else f"{s[:limit]}...(+{len(s) - limit} chars)"


@dataclass(slots=True)
class _Slot:
    last_logged: float = float("-inf")
    suppressed: int = 0


class ReportLimiter:
    """Decide which reports of a reason get a log line: the first at once, then one per
    ``interval_s``; ``offer`` returns None (stay quiet) or the number suppressed before it."""

    def __init__(self, interval_s: float = 10.0, max_reasons: int = 256) -> None:
        self.interval_s = interval_s
        self.max_reasons = max_reasons
        self._slots: dict[str, _Slot] = {}

    def offer(self, reason: str, now: float, n: int = 1) -> int | None:
        slot = self._slots.get(reason)
        if slot is None:
            if len(self._slots) >= self.max_reasons:
                reason = "other"
            slot = self._slots.setdefault(reason, _Slot())
        if now - slot.last_logged >= self.interval_s:
            suppressed, slot.suppressed, slot.last_logged = slot.suppressed, n - 1, now
            return suppressed
        slot.suppressed += n
        return None
