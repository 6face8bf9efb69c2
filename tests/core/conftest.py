"""Fixtures shared by the core tests."""

import pytest


@pytest.fixture(scope='module')
def one_thread():
    """One torch thread: faster for tiny batches on a shared machine, and reproducible results
    need the same thread count anyway. Use with `pytestmark = pytest.mark.usefixtures(...)`."""
    import torch

    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(threads)
