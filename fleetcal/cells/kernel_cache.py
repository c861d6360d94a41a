"""numba's on-disk cache of a kernel is invalidated when the kernel's own file changes, not
when a kernel it calls (or a constant it reads) in another file does, a documented limit of
numba's caching: after such an edit the caller keeps the old compiled code, and a fused
kernel (front_pass, agent_pass, twin_pass) would silently stop being bitwise its parts.

A module whose cached kernels use other modules' kernels or constants calls `depends_on`
once its kernels are defined. The digest of those modules' sources joins the source stamp
numba keeps in each kernel's cache index: an index written under other sources is not
loaded, so the kernel compiles afresh. Each process stamps with the sources it imported,
as numba does for the kernel's own file, so a long-lived process that loaded the old
sources never passes its compile off as the new one.
"""

from __future__ import annotations

import hashlib
from pathlib import Path
from types import ModuleType

from numba.core.caching import FunctionCache
from numba.core.registry import CPUDispatcher


def sources_digest(modules: tuple[ModuleType, ...]) -> str:
    """SHA-256 of the modules' source files, in the order given."""
    h = hashlib.sha256()
    for m in modules:
        h.update(Path(m.__file__ or "").read_bytes())
    return h.hexdigest()


def depends_on(namespace: dict, *modules: ModuleType) -> list[str]:
    """Join the digest of `modules` to the cache stamp of every cached kernel defined in
    `namespace` (a module's globals()); returns their names. Where numba's cache has no
    such stamp (another numba), the kernels keep numba's own invalidation."""
    digest = sources_digest(modules)
    owner = namespace.get("__name__", "")
    stamped = []
    for name, obj in list(namespace.items()):
        cache = getattr(obj, "_cache", None)
        if not isinstance(obj, CPUDispatcher) or not isinstance(cache, FunctionCache):
            continue
        if obj.py_func.__module__ != owner:
            continue  # imported from another module: that module stamps its own
        index = getattr(getattr(cache, "_cache_file", None), "_source_stamp", None)
        if index is None:
            continue
        cache._cache_file._source_stamp = (index, digest)
        stamped.append(name)
    return stamped
