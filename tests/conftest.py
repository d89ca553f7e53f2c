"""Test-session hygiene: a paced machine loop that a test module leaves running would go on
logging into later modules' captured output (their one-line-error checks then fail)."""

import os
import tempfile
import warnings

import pytest

from awp_console.runtime import PACED

# the session's own disk cache (sim/modal_cache.py), shared with the processes it starts: the
# suite never writes into the user's ~/.cache, and starts from a cold cache as a fresh install does
os.environ.setdefault("AWP_CACHE_DIR", tempfile.mkdtemp(prefix="awp-test-cache-"))


@pytest.fixture(autouse=True, scope="module")
def _no_paced_loop_outlives_its_module(request):
    before = set(map(id, PACED))
    yield
    for lp in [lp for lp in list(PACED) if id(lp) not in before and lp.running]:
        warnings.warn(f"{request.module.__name__} left a paced MachineLoop running; stopped", stacklevel=1)
        lp.stop()
