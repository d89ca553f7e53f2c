# Coordinated (cartesian) control: the tip moves in a straight line while the machine moves
# every joint together (the paper's closed-loop mode; ISO 18878: the machine's control modes).
kind: exercise
id: cartesian
title: Drive the tip in cartesian mode
reference: "ISO 18878 practical part: the machine's control modes; ANSI/SAIA A92.24 familiarization with the MEWP"
task: cartesian
mode: cartesian
guidance: >-
  Closed-loop (cartesian) mode. Move the basket straight out by at least 3 m, keeping its
  height within 0.15 m and its heading within 2 degrees (correct with the rotate stick).
time_limit_s: 90.0
start: {theta1_deg: 0.0, theta2_deg: -73.3, l3_m: 10.44, theta5_deg: 0.0}
criteria:
  - {metric: reach_gained_m, op: ">=", threshold: 3.0, unit: m, label: "out by at least 3 m"}
  - {metric: height_deviation_m, op: "<=", threshold: 0.15, unit: m, label: "height held within 0.15 m"}
  - {metric: heading_drift_deg, op: "<=", threshold: 2.0, unit: deg, label: "heading held within 2 deg"}
  - {metric: time_s, op: "<=", threshold: 90, unit: s, label: "within 90 s"}
