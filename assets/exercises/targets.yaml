# Positioning: bring the platform to marked positions in order, as in the practical test's
# "position the platform at a designated point" tasks (ISO 18878, A92.24 operator evaluation).
kind: exercise
id: targets
title: Reach three targets in order
reference: "ISO 18878 practical part: positioning the platform at designated points; ANSI/SAIA A92.24 operator evaluation"
task: targets
mode: cartesian
guidance: >-
  Closed-loop (cartesian) mode. Drive the basket to target 1, then 2, then 3. A target counts
  when the basket is within 0.15 m of it and stays there for one second. Slow down before
  each target: creep the last metre.
time_limit_s: 240.0
start: {theta1_deg: 0.0, theta2_deg: -73.3, l3_m: 10.44, theta5_deg: 0.0}
targets:
  - {x_m: 11.5, y_m: 2.0, z_m: 4.0}
  - {x_m: 13.0, y_m: -1.5, z_m: 6.0}
  - {x_m: 10.5, y_m: 0.5, z_m: 2.5}
tolerance_m: 0.15
hold_s: 1.0
criteria:
  - {metric: targets_reached, op: ">=", threshold: 3, unit: count, label: "all three targets, in order"}
  - {metric: max_target_error_m, op: "<=", threshold: 0.15, unit: m, label: "within +-0.15 m when taken"}
  - {metric: time_s, op: "<=", threshold: 240, unit: s, label: "within 4 minutes"}
