# A machine fault: the controller's plausibility check stops the boom; the operator presses the
# emergency stop, waits for the fault to be dealt with, resets and makes a controlled descent
# (ISO 18878 / A92.24: emergency stop and emergency lowering procedures).
kind: exercise
id: fault
title: Respond to a fault (e-stop, controlled descent)
reference: "ISO 18878 practical part: emergency stop and emergency lowering; ANSI/SAIA A92.24 emergency procedures"
task: fault
mode: open_loop
guidance: >-
  Open-loop mode. Raise the boom. A sensor fails and the machine stops with a fault. Press
  E-STOP within 3 s. When the fault has been repaired, release and reset the e-stop, then
  lower the boom at least 1 m, slowly (never faster than 0.6 m/s).
time_limit_s: 60.0
start: {theta1_deg: 0.0, theta2_deg: -75.0, l3_m: 12.0, theta5_deg: 0.0}
faults:
  - {fault: lift_laser_failure, at_s: 4.0, clear_after_s: 5.0}
criteria:
  - {metric: stop_seen, op: ">=", threshold: 1, unit: count, label: "the machine stopped on the fault"}
  - {metric: estop_reaction_s, op: "<=", threshold: 3.0, unit: s, label: "e-stop within 3 s"}
  - {metric: lowered_m, op: ">=", threshold: 1.0, unit: m, label: "lowered at least 1 m after the reset"}
  - {metric: max_descent_mps, op: "<=", threshold: 0.6, unit: m/s, label: "descent never faster than 0.6 m/s"}
