"""Generated dumps shared by the pipeline tests (module-scoped: generation takes seconds)."""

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
