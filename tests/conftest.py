"""Shared test settings: hypothesis profiles (CI runs the default; `-p dev` is not needed)."""

import pytest
from hypothesis import HealthCheck, settings

settings.register_profile(
    "default", max_examples=200, deadline=None, suppress_health_check=[HealthCheck.too_slow]
)
settings.load_profile("default")


@pytest.fixture
def discrete_step():
    """Applies a system's unique periodic discrete update to its context, in place."""

    def step(system, context):
        context.get_mutable_discrete_state().SetFrom(
            system.EvalUniquePeriodicDiscreteUpdate(context)
        )

    return step
