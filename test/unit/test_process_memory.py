"""pr2_perception.process_memory: glibc's malloc thresholds set where there is glibc, nothing where there is not."""
import ctypes
import platform

import pytest

from pr2_perception import process_memory


@pytest.mark.skipif(platform.libc_ver()[0] != "glibc", reason="glibc only")
def test_thresholds_take_on_glibc():
    assert process_memory.keep_freed_memory() is True


def test_no_libc_is_no_error(monkeypatch):
    def missing(*args, **kwargs):
        raise OSError("no libc here")
    monkeypatch.setattr(ctypes, "CDLL", missing)
    assert process_memory.keep_freed_memory() is False
