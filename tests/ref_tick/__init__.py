"""The controller tick as it was before the fast paths of issue 15 (a frozen copy of
awp_console/control/ at commit 7b4a6f0): the reference the fast tick is compared with
(tests/test_tick_reference.py). Not used by the package. A deliberate change of the tick's
behaviour changes this copy with it (and says so in its commit)."""
