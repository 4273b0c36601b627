"""Errors that name the configuration key or file at fault.

Every bad input in the toolkit ends as one line of the form ``<key>: <what is wrong>``, where the key
is the dotted path of the offending config entry (``plant.num``, ``method.bounds.lb``) or the path of
the offending file. Components raise :class:`ConfigError` with the key they know (``num``), and the
pipeline prefixes the config group (``plant``) with :meth:`ConfigError.within`.
"""

from __future__ import annotations


class UserError(Exception):
    """An error whose message is written for the user, in one line (no type name is added to it)."""


class ConfigError(UserError, ValueError):
    """A configuration value, data file or data set that cannot be used.

    Parameters
    ----------
    key : str
        Dotted config key or file path that is at fault (may be empty).
    message : str
        What is wrong, in one line.
    """

    def __init__(self, key: str, message: str):
        self.key = key
        self.message = message
        super().__init__(f"{key}: {message}" if key else message)

    def __reduce__(self):  # (picklable: an error raised in a sweep's worker process reaches the parent whole)
        return type(self), (self.key, self.message)

    def within(self, prefix: str) -> ConfigError:
        """Return the same error with ``prefix`` prepended to its key (a file's path is left as it is:
        ``data./runs/a.csv`` would name neither a key nor the file)."""
        if not prefix or is_file_key(self.key):
            return self
        key = f"{prefix}.{self.key}" if self.key else prefix
        err = ConfigError(key, self.message)
        err.__cause__ = self.__cause__
        return err


def is_file_key(key: str) -> bool:
    """Whether an error's key is a file's path rather than a dotted config key."""
    return "/" in key or "\\" in key


class DataError(ConfigError):
    """Data that a method cannot use (NaN, too short, not persistently exciting, ...)."""


class PlantError(UserError, RuntimeError):
    """A plant that failed while it ran (an FMU's step, a device that stopped answering or left its
    limits): the reason in one line, naming the plant (``plant: device did not answer within 0.05 s``)."""


def one_line(err: BaseException) -> str:
    """The one line a user reads of an error: the message of a :class:`UserError` (``key: message``
    for a config error), else ``Type: first line``."""
    text = str(err).strip().splitlines()
    if isinstance(err, UserError):
        return text[0] if text else type(err).__name__
    return f"{type(err).__name__}: {text[0] if text else ''}".rstrip(": ")
