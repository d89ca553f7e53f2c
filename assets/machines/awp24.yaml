# The 24 m articulated boom lift of the paper ("Motion Control of an Aerial Work Platform").
# SI units everywhere. Geometry and data-sheet facts are shared; `plant` is the twin's truth;
# `controller` holds the ECU's own estimates and tuning (docs/design.md section 1).
kind: awp
name: awp24
description: 24 m telescopic boom lift, slew + lift + 3-piece telescope + basket yaw, 227 kg rated
rated_payload_kg: 227.0            # paper section II
# The CAN mapping (assets/can/*.yaml, docs/interfaces.md "CAN mapping"): awp_j1939.yaml (our
# proprietary valve command) or awp_isobus.yaml (ISO 11783-7 auxiliary valve commands).
can: {mapping: awp_j1939.yaml}

geometry:
  base_height_m: 2.0               # O0 (slew axis at boom-pivot height) above ground
  # Table II. The paper writes theta4 = theta2; with the DH rows below the basket is level only
  # for theta4 = -theta2 (R = Rz(theta1) Rz(theta5), z5 up), so the coupling gain is -1.
  # theta2 is measured from the vertical: forward reach r = -l3 sin(theta2) (eq. 7).
  dh:
    - {joint: theta1, type: revolute,  a_m: 0.50, alpha_deg:  90.0}   # a1 = L_O0O1
    - {joint: theta2, type: revolute,  a_m: 0.0,  alpha_deg: -90.0}
    - {joint: l3,     type: prismatic, a_m: 0.0,  alpha_deg:  90.0}
    - {joint: theta4, type: revolute,  a_m: 0.0,  alpha_deg: -90.0, coupled_to: theta2, coupling_gain: -1.0}
    - {joint: theta5, type: revolute,  a_m: 0.0,  alpha_deg:   0.0}
  # Eq. 11: angle BO1A = 90 deg + angle O0O1A - theta2 - angle BO1O3.
  # docs/design.md proposed angle O0O1A = 75 deg; with this theta2 convention that puts the cylinder's
  # stroke at boom elevations -64..+36 deg. 124 deg (A 56 deg below the pivot, forward) maps the
  # 1.719..3.100 m cylinder onto elevations -15..+85 deg, which a 24 m platform height needs.
  lift_mount: {L_AO1_m: 1.00, L_BO1_m: 2.20, angle_O0O1A_deg: 124.0, angle_BO1O3_deg: 8.0}
  l3_retracted_m: 8.75             # sections 8.40/8.30/8.15 m, 1.0 m minimum overlap
  tele_ratio: 2.0                  # both stages extend together: l3 moves twice the cylinder
  chassis: {length_m: 8.0, width_m: 2.5, rear_track_m: {min: 2.58, max: 3.80}, turntable_radius_m: 1.2}

hardware:
  lift_cylinder: {bore_m: 0.160, rod_m: 0.100, closed_length_m: 1.719, stroke_m: 1.381}
  tele_cylinder: {bore_m: 0.100, rod_m: 0.070, closed_length_m: 0.0, stroke_m: 6.95}
  slew_drive: {displacement_m3_rev: 5.0e-5, gear_ratio: 120.0}    # 50 cc/rev motor, 120:1 ring
  yaw_drive: {displacement_m3_rev: 2.0e-5, gear_ratio: 60.0}      # basket rotator
  valves:                          # flow-demand sections, pressure compensated
    slew: {max_flow_m3s: 7.0e-5}   # 4.2 L/min -> 0.073 rad/s
    lift: {max_flow_m3s: 6.0e-4}   # 36 L/min -> 0.030 m/s piston side
    tele: {max_flow_m3s: 1.0e-3}   # 60 L/min -> 0.25 m/s of l3
    yaw:  {max_flow_m3s: 3.0e-5}   # 1.8 L/min -> 0.16 rad/s
    deadband_frac: 0.02            # data sheet: no flow for |demand| <= 2 % of the range

limits:
  joints:
    theta1_deg: {min: -350.0, max: 350.0}
    theta2_deg: {min: -104.0, max: -14.0}      # elevation -14..+76 deg
    l3_m: {min: 8.75, max: 22.65}
    theta5_deg: {min: -80.0, max: 80.0}
  cartesian:
    v_xy_max_mps: 0.5
    v_z_max_mps: 0.4
    phi_rate_max_deg_s: 10.0
    z_min_m: -1.5                  # tip 0.5 m above ground
    reach_max_m: 22.0

sensors:
  lift_laser:        {rate_hz: 100.0, noise_std: 2.0e-4, quantization: 1.0e-4, latency_s: 0.010}
  tele_laser:        {rate_hz: 100.0, noise_std: 5.0e-4, quantization: 1.0e-4, latency_s: 0.010}
  slew_encoder:      {rate_hz: 100.0, noise_std: 0.0,    quantization: 9.587e-5, latency_s: 0.005}  # 16 bit
  yaw_encoder:       {rate_hz: 100.0, noise_std: 0.0,    quantization: 3.835e-4, latency_s: 0.005}  # 14 bit
  # MEMS unit on the basket's front rail: specific force (about +9.81 m/s^2 up at rest) in the
  # basket frame (x along the basket's heading theta1 + theta5, y left, z up); offset from O5
  tip_accelerometer: {rate_hz: 200.0, noise_std: 0.01,   quantization: 1.2e-3,  latency_s: 0.005,   # +-4 g, 16 bit
                      mount_offset_m: [0.6, 0.0, 1.1]}
  valve_status:      {rate_hz: 100.0, noise_std: 1.0e-6, quantization: 1.0e-7,  latency_s: 0.010}

plant:
  step_s: 0.001
  seed: 1
  boom:
    sections:                      # outer (base) first
      - {length_m: 8.40, EI_lift_Nm2: 1.55e8, EI_slew_Nm2: 1.55e8, mass_per_length_kg_m: 240.5}
      - {length_m: 8.30, EI_lift_Nm2: 7.48e7, EI_slew_Nm2: 7.48e7, mass_per_length_kg_m: 123.9}
      - {length_m: 8.15, EI_lift_Nm2: 2.29e7, EI_slew_Nm2: 2.29e7, mass_per_length_kg_m: 44.0}
    min_overlap_m: 1.0
    basket_mass_kg: 173.0
    damping_lift: {zeta_ref: 0.026, l3_ref_m: 15.70, exponent: 0.6}
    damping_slew: {zeta_ref: 0.026, l3_ref_m: 15.70, exponent: 0.6}
  root:
    # In series with the oil columns. Lift: the cylinder's oil (lever arm and stroke from eq. 11)
    # is 9.2e7 N m/rad with the boom horizontal; 1.21e8 of structure puts the series root at
    # 5.2e7, which gives 9.2 rad/s at half extension, boom horizontal, rated load (docs/design.md 4.1).
    lift_structure_Nm_rad: 1.21e8
    # Slew: ring, pinion and turntable; with the slew motor's trapped oil (8.5e7 N m/rad at the
    # turntable) the lateral mode lands at 9.0 rad/s at half extension, boom horizontal (lift: 9.2).
    slew_structure_Nm_rad: 1.10e8
    oil_bulk_modulus_Pa: 1.4e9
    lift_line_volume_m3: 2.0e-3    # hose + valve volume on each cylinder side
    slew_motor_volume_m3: 3.0e-5   # per motor side: valve block flanged on the motor
  valves: {bandwidth_hz: 6.0, damping: 0.8, deadband_frac: 0.02, supply_pressure_Pa: 2.5e7, compensator_margin_Pa: 1.5e6}
  load_cell: {rate_hz: 10.0, noise_std: 2.0, quantization: 0.5, latency_s: 0.05}   # basket load sensing, kg
  pressure_sensor: {noise_std: 2.0e4, quantization: 1.0e4}   # valve port pressures, Pa
  start_pose: {theta1_deg: 0.0, theta2_deg: -75.0, l3_m: 8.75, theta5_deg: 0.0}  # boom 15 deg up, retracted
  modal_refresh_s: 0.01          # the plant re-reads its modal table every 10 ms

controller:
  rate_hz: 100.0
  axis:                            # eq. 13, velocity units (see AxisGains); ki = kp^2/4: critically damped PI on an integrating actuator
    slew: {kf: 1.0, kp_per_s: 2.0, ki_per_s2: 1.0, integral_limit: 0.05}
    lift: {kf: 1.0, kp_per_s: 2.0, ki_per_s2: 1.0, integral_limit: 0.05}
    tele: {kf: 1.0, kp_per_s: 2.0, ki_per_s2: 1.0, integral_limit: 0.10}
    yaw:  {kf: 1.0, kp_per_s: 2.0, ki_per_s2: 1.0, integral_limit: 0.05}
  # Eqs. 9-10 estimates (uniform beam) + root compliance, from a static calibration: the boom
  # parked at 6 lengths x 5 elevations, empty and rated basket, tip surveyed against the ECU's
  # rigid FK of its own sensors (`awp-console experiment calibrate --deflection`), least squares
  # with the data-sheet basket mass. Effective values, not section properties: the laser on the
  # lift cylinder already sees the oil's share of the root rotation, and one uniform EI stands for
  # three stepped sections (so EI comes out stiff and the root soft). Max fit residual 0.018 m
  # (the drawing-based first guess EI 2.3e8, rho 150, root 3.0e7 left 0.22 m).
  deflection:
    EI_Nm2: 3.53e9
    rho_kg_m: 77.0
    tip_mass_kg: 173.0
    root_stiffness_Nm_rad: 1.589e7
  payload_kg: 227.0                # assumed basket load when no load-cell reading is fresh
  payload_from_load_cell: true     # SDC uses the basket load cell, low-passed over load_filter_s
  load_filter_s: 1.0
  # pressure-based payload estimate beside the load cell (lift-cylinder statics inverted): the
  # boom's mass moment about the pivot, M0 + M1 l3, from the section masses of the data sheet
  payload_estimate: {boom_moment_kg_m: 7100.7, boom_moment_per_l3_kg: 872.79, basket_mass_kg: 173.0, filter_s: 1.0}
  # eq. 14 calibration measured on the twin (`experiment calibrate --write ...`, boom horizontal,
  # at 0 and 227 kg). It replaces the inline modeling estimate below. The paper schedules on l3
  # alone ("payload negligibly small"); on this boom omega moves ~14 % between 0 and 227 kg, so the
  # table has a payload axis and the shaper follows the load cell (tvzv residual cut >= 95 %).
  shaper_calibration_file: awp24_shaper_cal.yaml
  shaper:                          # eq. 14 calibration; `experiment calibrate` rewrites it
    lift:                        # modeling estimate: the twin's modes, boom horizontal, 227 kg
      l3_m:        [8.75,   15.07,  22.65]
      omega_rad_s: [16.15, 9.67, 5.52]
      zeta:        [0.0369, 0.0266, 0.0209]
    slew:                        # modeling estimate: the twin's modes, boom horizontal, 227 kg
      l3_m:        [8.75,   15.07,  22.65]
      omega_rad_s: [15.76, 9.49, 5.45]
      zeta:        [0.0369, 0.0266, 0.0209]
  fixed_zv: {omega_rad_s: 9.2, zeta: 0.026}   # the paper's conventional ZV (half extension)
  safety:
    deadman_timeout_s: 0.5         # an operator command older than this counts as neutral
    stop_ramp_s: 0.5
    stale_cycles: 3
    overload_factor: 1.1
    overload_hold_s: 0.3
    loop_overrun_s: 0.1            # a paced tick starting this late stops motion
    plausibility:                  # sensor checks (docs/interfaces.md, "Faults")
      speed_margin: 1.5            # a reading may move 1.5x its actuator's top speed
      noise_sigmas: 8.0            # plus 8 sigma of its noise between two samples
      motion_window_s: 0.5         # reading vs valve flow, over 0.5 s ...
      motion_tol_s: 0.1            # ... within 0.1 s of travel at top speed
      valve_lag_s: 0.05            # valve spool response, 6 Hz class (data sheet)
      flow_tol_frac: 0.2           # measured flow vs demand: 20 % of max flow ...
      flow_window_s: 0.3           # ... for 0.3 s
  open_loop_deadband: 0.05
