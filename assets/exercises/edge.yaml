# Work along a structure: keep the platform's working point on a line of the building face,
# as when cleaning or inspecting a facade (the paper's tracking demo, section V).
kind: exercise
id: edge
title: Follow the building edge
reference: "ISO 18878 practical part: manoeuvring close to a structure; ANSI/SAIA A92.24 operator evaluation"
task: edge
mode: cartesian
guidance: >-
  Closed-loop (cartesian) mode, the building in front. Put the laser dot on the green start
  point, then follow the drawn edge up the corner, along the roof line and down the far
  corner to the red end point; hold still at the end while the residual vibration is
  measured. Keep the basket facing the wall.
time_limit_s: 360.0
start: {theta1_deg: 23.2, theta2_deg: -84.96, l3_m: 14.79, theta5_deg: -23.2}
criteria:
  - {metric: max_error_m, op: "<=", threshold: 0.35, unit: m, label: "the dot never more than 0.35 m off the edge"}
  - {metric: rms_error_m, op: "<=", threshold: 0.15, unit: m, label: "RMS off the edge at most 0.15 m"}
  - {metric: time_s, op: "<=", threshold: 300, unit: s, label: "edge done in 5 minutes"}
  - {metric: residual_rms_mps2, op: "<=", threshold: 0.3, unit: m/s^2, label: "still at the end"}
