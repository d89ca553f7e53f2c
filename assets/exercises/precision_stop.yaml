# Approach an obstacle and stop beside it: the practical test's "approach a structure" task
# (ISO 18878; A92.24: awareness of the platform's extent, no contact).
kind: exercise
id: precision_stop
title: Precision stop beside an obstacle
reference: "ISO 18878 practical part: approaching a structure or obstacle; ANSI/SAIA A92.24 operator evaluation"
task: precision_stop
mode: cartesian
guidance: >-
  Closed-loop (cartesian) mode. A beam stands ahead of the basket. Move the basket forward and
  stop with its front between 0.1 m and 0.5 m from the beam: no contact, and no creeping past
  your stopping point and back. Slow down early.
time_limit_s: 120.0
start: {theta1_deg: 0.0, theta2_deg: -73.3, l3_m: 10.44, theta5_deg: 0.0}
obstacle: {x_min: 14.0, x_max: 14.4, y_min: -3.0, y_max: 3.0, z_min: -2.0, z_max: 8.0}
basket_half_m: 0.6
criteria:
  - {metric: min_clearance_m, op: ">=", threshold: 0.1, unit: m, label: "never closer than 0.1 m (no contact)"}
  - {metric: final_gap_m, op: "<=", threshold: 0.5, unit: m, label: "stopped within 0.5 m"}
  - {metric: overshoot_m, op: "<=", threshold: 0.05, unit: m, label: "no overshoot past the stop"}
  - {metric: time_s, op: "<=", threshold: 120, unit: s, label: "within 2 minutes"}
