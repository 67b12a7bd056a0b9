"""pr2_perception.compute_threads: the numeric libraries' thread limit perception_node sets at start-up."""
from threadpoolctl import threadpool_info, threadpool_limits

from pr2_perception.compute_threads import limit_threads, single_threaded


def _threads():
    return {pool["internal_api"]: pool["num_threads"] for pool in threadpool_info()}


def test_limit_threads_limits_and_restores():
    import numpy as np   # noqa: F401  (loads OpenBLAS, so there is a pool to limit)
    with threadpool_limits(limits=2):           # the tests run with OMP_NUM_THREADS=1: start from 2
        before = _threads()
        assert before and set(before.values()) == {2}
        limiter = limit_threads(1)
        assert set(_threads().values()) == {1}
        limiter.restore_original_limits()
        assert _threads() == before
        assert limit_threads(0) is None and _threads() == before   # 0: the libraries' defaults, untouched
        with single_threaded():
            assert set(_threads().values()) == {1}
        assert _threads() == before
