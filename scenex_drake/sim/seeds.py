"""One ``random_seed`` per scenario; every other seed follows from it unless set.

Seeded sections are the scenario attributes named in :data:`SEED_STREAMS`; each
has a ``seed`` field that is None until set in YAML or derived here.
"""

import numpy as np

from scenex_drake.errors import ScenexError

#: the sections whose ``seed`` follows ``random_seed`` unless set, with the
#: stream number each gets (never renumber: it would change every derived seed)
SEED_STREAMS = {"random_objects": 1, "touch": 2, "exploration": 3}


def derived_seed(random_seed: int, section: str) -> int:
    """The seed of ``section`` ('random_objects', 'touch', 'exploration') from ``random_seed``.

    The derivation is ``numpy.random.SeedSequence([random_seed, stream])``'s first
    32-bit word, ``stream`` from :data:`SEED_STREAMS`: streams are independent of
    each other, and the same ``random_seed`` always gives the same seeds.
    """
    if isinstance(random_seed, bool) or not isinstance(random_seed, int) or random_seed < 0:
        raise ScenexError(f"random_seed must be an integer >= 0, got {random_seed!r}")
    entropy = [random_seed, SEED_STREAMS[section]]
    return int(np.random.SeedSequence(entropy).generate_state(1)[0])


def resolve_seeds(scenario: object) -> object:
    """Fills every unset (None) section seed of ``scenario`` from its ``random_seed``."""
    for section in SEED_STREAMS:
        config = getattr(scenario, section)
        if config is not None and config.seed is None:
            config.seed = derived_seed(scenario.random_seed, section)
    return scenario
