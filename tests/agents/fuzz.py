"""Hypothesis settings shared by the property tests: a fixed draw in CI, a hunt on request.

``HONU_FUZZ_RANDOM=1`` draws at random; ``HONU_FUZZ_EXAMPLES=400`` draws more.
"""

import os

import hypothesis


def fuzz_settings(examples: int) -> hypothesis.settings:
    """``examples`` draws (or ``HONU_FUZZ_EXAMPLES``), derandomized unless hunting."""
    return hypothesis.settings(
        max_examples=int(os.environ.get("HONU_FUZZ_EXAMPLES", examples)),
        deadline=None,
        derandomize=not os.environ.get("HONU_FUZZ_RANDOM"),
        suppress_health_check=list(hypothesis.HealthCheck),
    )
