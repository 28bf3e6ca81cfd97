"""Errors of the sweep layer (both are :class:`musclepipe.errors.InputError`: exit code 2)."""

from musclepipe.errors import InputError


class ConfigError(InputError):
    """A bad sweep config, override or option; nothing has been run or written."""


class OverrideError(ConfigError):
    """An override that does not parse."""
