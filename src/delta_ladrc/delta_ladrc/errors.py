"""Errors and warnings of delta_ladrc.

Protocol: configuration problems are refused when a parameter set is built (``__post_init__``)
with a :class:`ConfigError` whose message names the field and its accepted range. Nothing in a
controller's ``update()`` raises: a non-finite input there holds the last command and sets the
controller's ``fault`` attribute instead.
"""

from __future__ import annotations

__all__ = ['DeltaLadrcError', 'ConfigError', 'ObserverTooFastWarning']


class DeltaLadrcError(Exception):
    """Base class of every error raised by delta_ladrc."""


class ConfigError(DeltaLadrcError, ValueError):
    """A controller or analysis parameter is outside its accepted range.

    The message starts with the parameter name, for example
    ``"observer_bandwidth_rad_s must be finite and > 0, got -1.0"``.
    """


class ObserverTooFastWarning(UserWarning):
    """The observer bandwidth is high for the sample time (w_o h > 0.5).

    The ZOH current-form observer itself stays stable far beyond this, but the loop loses its
    tolerance to a one-sample delay, sensor filtering and b0 error (docs/model.md section 5:
    with one sample of delay the loop goes unstable near w_o h = 0.85 for w_o/w_c = 3).
    """
