# Smooth operation without the machine's help: the vibration shaper off, the operator's own
# stick work keeps the platform from swinging (ISO 18878: "smooth operation of the controls").
kind: exercise
id: smooth
title: Smooth operation (shaper off)
reference: "ISO 18878 practical part: smooth, progressive use of the controls; ANSI/SAIA A92.24 operator evaluation"
task: smooth
mode: open_loop
shaper: none
guidance: >-
  Open-loop mode with the vibration shaper OFF. Raise the boom by at least 10 degrees, then
  stop so that the basket does not swing: bring the stick back slowly (over two seconds or
  more), never let it snap back. The residual vibration is measured for 5 s after the stop.
time_limit_s: 60.0
start: {theta1_deg: 0.0, theta2_deg: -80.0, l3_m: 15.0, theta5_deg: 0.0}
criteria:
  - {metric: lift_travel_deg, op: ">=", threshold: 10, unit: deg, label: "raised at least 10 deg"}
  - {metric: residual_rms_mps2, op: "<=", threshold: 0.08, unit: m/s^2, label: "residual vibration at most 0.08 m/s^2 RMS"}
  - {metric: time_s, op: "<=", threshold: 60, unit: s, label: "within a minute"}
