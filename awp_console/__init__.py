"""awp-console: operator console and digital twin for an articulated aerial work platform."""

__version__ = "0.1.0"
