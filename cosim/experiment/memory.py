"""Hand the memory a stage of ``quadcosim compare`` freed back to the system."""
from __future__ import annotations

import ctypes
import gc

__all__ = ["release_memory"]


def release_memory() -> None:
    """Hand the memory freed by a stage back to the system: the runs' threads
    leave it in their malloc arenas, where glibc keeps it (``malloc_trim``,
    as Dask does for its workers; elsewhere nothing is done)."""
    gc.collect()
    trim = getattr(ctypes.CDLL(None), "malloc_trim", None)
    if trim is not None:
        trim(0)
