"""numba's on-disk cache of a kernel is invalidated when the kernel's own file changes, not
when a kernel it calls in another file does (a documented limit of numba's caching): after
such an edit the caller keeps the old compiled callee, and a fused kernel (front_pass,
agent_pass, twin_pass) would silently stop being bitwise its parts. A module whose cached
kernels call into other modules' kernels calls `depends_on` once its kernels are defined:
their cache entries are dropped whenever any of those modules' sources changed since the
entries were written, so the next call compiles them afresh.
"""

from __future__ import annotations

import hashlib
from pathlib import Path
from types import ModuleType

from numba.core.caching import FunctionCache
from numba.core.registry import CPUDispatcher

STAMP_SUFFIX = ".callees"


def sources_digest(modules: tuple[ModuleType, ...]) -> str:
    """SHA-256 of the modules' source files, in the order given."""
    h = hashlib.sha256()
    for m in modules:
        h.update(Path(m.__file__ or "").read_bytes())
    return h.hexdigest()


def depends_on(namespace: dict, *modules: ModuleType) -> list[str]:
    """Flush the cache of every cached kernel in `namespace` (a module's globals()) whose
    stamp does not hold the digest of `modules`; write the stamp. Returns the names
    flushed. A cache folder that cannot be written leaves the kernels as numba has them."""
    digest = sources_digest(modules)
    flushed = []
    owner = namespace.get("__name__", "")
    for name, obj in list(namespace.items()):
        cache = getattr(obj, "_cache", None)
        if not isinstance(obj, CPUDispatcher) or not isinstance(cache, FunctionCache):
            continue
        if obj.py_func.__module__ != owner:
            continue  # imported from another module: that module stamps its own
        stamp = Path(cache.cache_path) / f"{owner}.{name}{STAMP_SUFFIX}"
        try:
            if stamp.is_file() and stamp.read_text() == digest:
                continue
            cache.flush()
            stamp.parent.mkdir(parents=True, exist_ok=True)
            stamp.write_text(digest)
        except OSError:
            continue
        flushed.append(name)
    return flushed
