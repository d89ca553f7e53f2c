"""A frozen copy of awp_console/control as of commit 92d9d13 (before the tick's speed-up, issue 15):
the reference that tests/test_controller_reference.py runs side by side with the current
controller. Only the imports between these modules are changed (to this package). Do not edit
to make a test pass: the point is that it stays the old code path."""
