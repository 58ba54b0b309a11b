import os

import pytest
from hypothesis import HealthCheck, settings

# In CI (CI=true) the examples are derandomized: the same cases every run, so a landing is not
# decided by a draw; developers' runs keep exploring new ones.
settings.register_profile("ci", max_examples=150, deadline=None,
                          suppress_health_check=[HealthCheck.too_slow],
                          derandomize=bool(os.environ.get("CI")))
settings.register_profile("dev", max_examples=60, deadline=None,
                          suppress_health_check=[HealthCheck.too_slow])
settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "ci"))


@pytest.fixture(autouse=True)
def _own_state_dir(tmp_path_factory: pytest.TempPathFactory, monkeypatch: pytest.MonkeyPatch
                   ) -> None:
    """Each test's companion, in process or a child, keeps its records in a state directory of
    its own, never the user's (``~/.local/state/companion``, which parallel tests would share)."""
    monkeypatch.setenv("COMPANION_STATE_DIR", str(tmp_path_factory.mktemp("state")))
