"""How many threads the numeric libraries (OpenBLAS and OpenMP under numpy, scipy, scikit-learn, Open3D) may use.

Their default is one per core. A frame's linear algebra is small (3 x 3 eigenproblems, an 8 x 198 product), so
the extra threads add nothing but their spin-waiting after each call: measured on a 2-core machine, the callback
on a recorded 640 x 480 cloud at 15 Hz took 124-127 % of a core with the default against 23-27 % with one thread,
at the same latency (a throw-away loop); bench/soak.py through the launch file, 10 minutes: 136 % and a median
latency of 26.0 ms without the limit, 39 % and 28.1 ms with it.
"""
import contextlib


def limit_threads(n):
    """Limit BLAS and OpenMP to n threads in this process from now on (n <= 0: leave the libraries' defaults).
    Returns the limiter, also a context manager (restore_original_limits() or leaving it undoes the limit; dropping
    it does not), or None when nothing was limited."""
    if n <= 0:
        return None
    try:
        from threadpoolctl import threadpool_limits
    except ImportError:  # pragma: no cover - scikit-learn depends on it
        return None
    return threadpool_limits(limits=int(n))


def single_threaded():
    """Context that limits BLAS/OpenMP to one thread: a multi-threaded BLAS sums in another order, and the shape
    feature's PCA then differs in the last bits between a parent and a --jobs worker (measured: 1e-15)."""
    return limit_threads(1) or contextlib.nullcontext()
