"""Shared pytest setup: Warp initialised once, and a ``device`` fixture over CPU and CUDA (when present)."""

import pytest

from warpmps import runtime

wp = runtime.init()  # Warp started once, quietly (WARPMPS_VERBOSE=1 shows its output)

from support import CPU_KERNELS, NO_CPU_REASON  # noqa: E402  (after runtime.init: Warp starts quietly)

_DEVICES = [pytest.param("cpu", id="cpu", marks=pytest.mark.skipif(not CPU_KERNELS, reason=NO_CPU_REASON))]
if wp.is_cuda_available():
    _DEVICES.append(pytest.param("cuda:0", id="cuda"))


@pytest.fixture(params=_DEVICES)
def device(request):
    """Warp device name: every test that takes it runs on the CPU and, when available, on cuda:0."""
    return request.param


def pytest_collection_modifyitems(config, items):
    """With pytest-xdist (``-n 2 --dist loadgroup``), each test module runs in one worker, so the runs
    a module caches for its tests (module fixtures, the study's and stability study's runs) are made
    once; a test that shares a run across modules names its group itself (``xdist_group``)."""
    for item in items:
        if item.get_closest_marker("xdist_group") is None:
            item.add_marker(pytest.mark.xdist_group(item.module.__name__))
