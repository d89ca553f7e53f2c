"""Sub-commands of ``awp-console``; see :mod:`awp_console.cli`."""
