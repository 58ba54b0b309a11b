import os

from hypothesis import HealthCheck, settings

# In CI (CI=true) the examples are derandomized: the same cases every run, so a landing is not
# decided by a draw; developers' runs keep exploring new ones.
settings.register_profile("ci", max_examples=150, deadline=None,
                          suppress_health_check=[HealthCheck.too_slow],
                          derandomize=bool(os.environ.get("CI")))
settings.register_profile("dev", max_examples=60, deadline=None,
                          suppress_health_check=[HealthCheck.too_slow])
settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "ci"))
