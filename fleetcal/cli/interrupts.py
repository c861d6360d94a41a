"""Ctrl-C as the user pressed it, also where compiled code wrapped it."""

from __future__ import annotations


def interrupted(exc: BaseException | None) -> bool:
    """Whether exc is a KeyboardInterrupt or was caused by one: numba's dispatcher turns an
    interrupt that lands in its own Python helpers (the unpickling of a kernel's globals) into
    a SystemError, "returned a result with an exception set", with the interrupt as cause."""
    seen: set[int] = set()
    while exc is not None and id(exc) not in seen:
        if isinstance(exc, KeyboardInterrupt):
            return True
        seen.add(id(exc))
        exc = exc.__cause__ or exc.__context__
    return False
