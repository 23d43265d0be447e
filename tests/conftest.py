"""Shared test settings: hypothesis profiles (CI runs the default; `-p dev` is not needed)."""

from hypothesis import HealthCheck, settings

settings.register_profile(
    "default", max_examples=200, deadline=None, suppress_health_check=[HealthCheck.too_slow]
)
settings.load_profile("default")
