"""Generated dumps shared by the pipeline tests (module-scoped: generation takes seconds)."""

import importlib.util
import sys
from pathlib import Path

import pytest

from synthetic.dump import SyntheticDumpSettings, make_synthetic_dump


@pytest.fixture(scope="session")
def operational_dump(tmp_path_factory):
    """The paper's 14 sensors, 90 s, transits, forcing lines, three card faults."""
    path = tmp_path_factory.mktemp("dumps") / "operational"
    return make_synthetic_dump(path, SyntheticDumpSettings(duration_s=90.0, name="e2e-operational", seed=7))


@pytest.fixture(scope="session")
def free_oscillation_dump(tmp_path_factory):
    """A free-oscillation test of the cabin (pendulum released at t = 2 s), 100 s."""
    path = tmp_path_factory.mktemp("dumps") / "free"
    return make_synthetic_dump(path, SyntheticDumpSettings(duration_s=100.0, kind="free-oscillation",
                                                           name="e2e-free", faults=False, seed=11))


@pytest.fixture(scope="session")
def check_html():
    """``check_html_in_browser`` of ``tests/browser.py`` (loaded by path: the tests are not a package)."""
    path = Path(__file__).resolve().parents[1] / "browser.py"
    spec = importlib.util.spec_from_file_location("oma_tests_browser", path)
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module  # its dataclass looks its module up there
    spec.loader.exec_module(module)
    return module.check_html_in_browser
