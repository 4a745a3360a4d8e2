import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).parent))

import pytest  # noqa: E402

#: the long validation runs, marked ``slow``: ``make test`` leaves them out, ``make test-slow``
#: runs them (CI runs both): 47 s in the CI run where make test took 4 min 16 s, up to about
#: 100 s when the machine is slow (26 + 23 + 17 + 30 s measured one by one on such a day).
SLOW = {
    # the hard case whose every integrator runs thousands of steps (Picard 2,471, explicit 14,136)
    "tests/test_hard_cases.py": ("seepage_switch",),
    # Example 2 explicit to 2 days (26 s), Example 3 at the paper's spacing to 40 days (23 s),
    # Example 6 in three soils to 120 min (17 s)
    "tests/test_muskat.py": ("test_short_run_",),
    "tests/test_examples.py": ("test_example3_runs_at_the_papers_spacing", "test_example6_"),
}


def pytest_collection_modifyitems(config, items):
    for item in items:
        for path, keys in SLOW.items():
            if item.nodeid.startswith(path) and any(k in item.nodeid for k in keys):
                item.add_marker(pytest.mark.slow)
