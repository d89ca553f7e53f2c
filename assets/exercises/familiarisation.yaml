# Familiarisation (ISO 18878 practical part, "familiarization with the controls"; ANSI/SAIA
# A92.24 function test): every boom function at the ground control, both ways, then the
# emergency stop and its reset. The boom starts stowed low, as the machine is handed over.
kind: exercise
id: familiarisation
title: Familiarisation with every function
reference: "ISO 18878 practical part: controls familiarisation and function test; ANSI/SAIA A92.24 pre-use function test"
task: familiarisation
mode: open_loop
guidance: >-
  Open-loop mode. Hold ENABLE and move each function a little, one at a time, both ways:
  slew left and right (stick 1 x), lift up and down (stick 1 y), telescope out and in
  (stick 2 x), basket rotate left and right (stick 2 y). Then press E-STOP, release it and
  reset it. Move slowly: a small, smooth movement is enough.
time_limit_s: 180.0
start: {theta1_deg: 0.0, theta2_deg: -75.0, l3_m: 9.5, theta5_deg: 0.0}
min_travel: 0.02          # rad or m of joint travel that counts as "moved"
criteria:
  - {metric: directions_done, op: ">=", threshold: 8, unit: count, label: "all 4 functions moved both ways"}
  - {metric: estop_tested, op: ">=", threshold: 1, unit: count, label: "e-stop pressed and reset"}
  - {metric: time_s, op: "<=", threshold: 180, unit: s, label: "within 3 minutes"}
