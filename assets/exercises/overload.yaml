# The load-sensing system stops the machine: the operator stops too, does not retry, waits
# for the load to be reduced, then lowers (ISO 18878 / A92.24: rated load, load sensing).
kind: exercise
id: overload
title: Respond to an overload
reference: "ISO 18878 practical part: rated load and the load-sensing system; ANSI/SAIA A92.24 emergency procedures"
task: overload
mode: open_loop
guidance: >-
  Open-loop mode. Raise the boom. During the lift extra load arrives in the basket and the
  overload alarm stops the machine. Let go of the controls at once (within 2 s) and do not
  try to move again while the alarm is on. When the load has been taken off and the alarm
  clears, lower the boom by at least half a metre.
time_limit_s: 60.0
start: {theta1_deg: 0.0, theta2_deg: -75.0, l3_m: 12.0, theta5_deg: 0.0}
faults:
  - {fault: overload, at_s: 4.0, clear_after_s: 6.0, params: {extra_kg: 45.0}}
criteria:
  - {metric: alarm_seen, op: ">=", threshold: 1, unit: count, label: "the overload alarm came"}
  - {metric: reaction_s, op: "<=", threshold: 2.0, unit: s, label: "controls released within 2 s"}
  - {metric: retries_during_alarm, op: "<=", threshold: 0, unit: count, label: "no retry while overloaded"}
  - {metric: lowered_m, op: ">=", threshold: 0.5, unit: m, label: "lowered 0.5 m after the load was off"}
