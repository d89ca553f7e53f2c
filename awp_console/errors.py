"""Exceptions that say what failed and are still standard ones (python-can style).

The command line catches :class:`AwpError` and prints its message as one line, no traceback.
"""

from __future__ import annotations


class AwpError(Exception):
    """Base of every error the user should see as one clear line."""


class ConfigError(AwpError, ValueError):
    """A machine file (or another YAML config) is wrong: names the file, the key path and why."""

    def __init__(self, file: str, key_path: str, message: str):
        self.file = file
        self.key_path = key_path
        self.message = message
        super().__init__(f"{file}: {key_path or '<root>'}: {message}")


class UnreachableError(AwpError, ValueError):
    """A Cartesian target lies outside the reachable envelope or the joint/actuator limits."""


class LinkError(AwpError):
    """The machine link failed (bus down, server gone, decode failure)."""


class LinkTimeout(LinkError, TimeoutError):
    """No sensor data arrived in time."""


class InputError(AwpError, ValueError):
    """Bad operator or command-line input (a joystick value, an argument)."""
