"""The one configuration error type: raised by the pipeline's config checks, the simulation configs
(fdi.datasets.splits) and the sweep settings; scripts/train.py reports it in one line with exit code 2.
Torch-free: the sweep's checks run on every start of the app."""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager


class ConfigError(ValueError):
    """A config value is missing, unknown or out of range; the message names the key and the value."""


@contextmanager
def config_errors(prefix: str = "") -> Iterator[None]:
    """Re-raise the ValueError or TypeError of a check applied to config values as a ConfigError
    with the same message (after `prefix`)."""
    try:
        yield
    except ConfigError:
        raise
    except (TypeError, ValueError) as err:
        raise ConfigError(f"{prefix}{err}") from None
