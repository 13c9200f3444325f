"""Thread pools pinned to what the work needs.

A robot's computer is always busy.  torch's default intra-op pool has one thread per core, and
on a loaded machine those threads spin against each other and against the other work:
``DeepSeeColor.fit(iters=40)`` on a 1.1 MP frame took 26.1 s with two threads and 1.9 s with
one beside two CPU-bound processes on a 2-core machine (``benchmarks/bench_color.py`` measures
it).  The colour model's updates work on a 16k-pixel subsample, far too little to share among
threads, so reefscout runs torch with one thread unless told otherwise.
"""

from __future__ import annotations

import threading
from collections.abc import Iterator
from contextlib import contextmanager

__all__ = ["torch_threads"]

_lock = threading.Lock()
_depth = 0
_saved = 0


@contextmanager
def torch_threads(n: int | None = 1) -> Iterator[None]:
    """Run the block with torch's intra-op pool at ``n`` threads (``None``: leave it as it
    is), restoring the previous count after the outermost block (nested and concurrent
    blocks from several Python threads share one setting: the pool is process-wide)."""
    global _depth, _saved
    if n is None:
        yield
        return
    import torch

    with _lock:
        if _depth == 0:
            _saved = torch.get_num_threads()
        _depth += 1
        if torch.get_num_threads() != n:
            torch.set_num_threads(int(n))
    try:
        yield
    finally:
        with _lock:
            _depth -= 1
            if _depth == 0 and torch.get_num_threads() != _saved:
                torch.set_num_threads(_saved)
