"""The training centre's engine: exercises run on the twin, scored against their criteria.

:mod:`.trace` records each control tick of an attempt, :mod:`.criteria` turns a trace into
the exercise's metrics (pure functions), :mod:`.attempt` runs one attempt (faults on schedule,
completion, time limit) and :mod:`.autopilot` holds the scripted driver of every exercise.
"""
