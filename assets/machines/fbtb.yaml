# The PNL Flexible Beam Test Bed as simulated in the thesis "Modeling and Control of a
# Hydraulically Actuated Flexible Robot Link of Variable Length" (seed 001, chapters 2-4 and the
# C source of Appendix A). SI units inside; the thesis's inch/psi values and units are kept in
# the comments (1 in = 0.0254 m, 1 psi = 6894.757 Pa, 1 lbf in = 0.1129848 N m).
kind: fbtb
name: fbtb
description: PNL Flexible Beam Test Bed, 6 rigid sections + 5 torsional springs, hydraulic base actuator

plant:
  beam:
    # Sections base -> tip. The code names the parts beam_16.4 / beam_32.8: 16.4 in = 0.41656 m,
    # 32.8 in = 0.83312 m (the text rounds to 0.42 / 0.83 m); 4.1656 m in all (text: 4.17 m).
    section_length_m: [0.41656, 0.83312, 0.83312, 0.83312, 0.83312, 0.41656]
    # Fig. 3a via the code: m = 18.7459 kg (end sections), M = 37.4918 kg (text: 18.8 / 37.6 kg);
    # 187.459 kg in all (text: 187.7 kg).
    mass_4m_kg: [18.7459, 37.4918, 37.4918, 37.4918, 37.4918, 18.7459]
    # Fig. 3b is missing; the code's start values for 2 -> 4 m give it: 2m, 2M, 2M, then three
    # near-massless sections ("about 0.01 kg": TeleGRIP rejects zero mass). The 2M entries are
    # trimmed by 0.01 kg each (code: 74.9835) so that both layouts carry the same 187.459 kg.
    mass_2m_kg: [37.4818, 74.9736, 74.9736, 0.01, 0.01, 0.01]
    joint_stiffness_Nm_rad: 39500.0     # 39.5 kN m/rad between sections (text, section 2.1)
    joint_damping_Nms_rad: 90.4         # 90.4 N m/(rad/s)
    # 70 kg Schilling Titan II + 170 kg platform, one point mass (the code moves four parts:
    # pallet, azimuth, upperarm, forearm; their masses and frames are not given).
    platform_mass_kg: 240.0
    platform_radius_4m_m: 4.1656        # at the beam end
    platform_radius_2m_m: 2.0           # "placed two meters from the base of the beam" (2.4.2)
    # code: the centroid moves by 2175 mm * g(s), g = s/5, s/3, s on s < 0.2, < 0.6, <= 1 of the
    # translation time (jumps at 0.2 and 0.6); linear: g = s.
    platform_profile: code
    mass_update_s: 0.1                  # "the cycle time is updated every one-tenth of a second"
  hydraulics:
    flow_model: orifice                 # orifice: eq. 9; linear: eq. 10
    Cv_m3_s_V_Pa05: 1.1999e-8           # code Cv = 0.0608 in^3/(s V psi^0.5) = 5 gpm at 1000 psi, 10 V
    Kq_m3_s_V: 3.1545e-5                # code Kq = 1.925 in^3/(s V) (= Cv sqrt(1000 psi))
    Kc_m3_s_Pa: 1.1408e-11              # code Kc = 0.0048 in^3/(s psi)
    supply_pressure_Pa: 2.0684271e7     # code Ps = 3000 psi ("made up"); text 2.07e7 N/m^2
    bulk_modulus_Pa: 6.894757e8         # code beta_e = 100000 psi
    total_volume_m3: 3.12993e-3         # code Vt = 191 in^3
    displacement_m3_rad: 8.91948e-4     # code Dm = 54.43 in^3/rad (controller's DM 0.0008919444)
    leakage_m3_s_Pa: 0.0                # code Ctm = 0.0
    motor_inertia_kg_m2: 0.274779       # code Jm = 2.432 "lbf/(in/s^2)", read as lbf in s^2
    motor_damping_Nms_rad: 564.924      # code Bm = 5000 lbf in s/rad ("I made this up")
    # eq. 12's Cd*Dm*mu = 0.05 * 54.43 * 0.1 = 0.272, added to Bm in the code, read as lbf in s/rad
    motor_extra_damping_Nms_rad: 0.0307488
    # code Cf: friction torque Dm*Cf*Ps = 1845 N m (eqs. 14-20, code); used by the code's model
    # only (on the shaft it would exceed the 1000 N m limit and lock the beam)
    coulomb_coefficient: 0.1
    # the test bed's Coulomb friction (section 3.3: "coulomb friction at low torque", 8 N m):
    # the consistent model's friction against the motion (at rest: the deadband below)
    coulomb_friction_Nm: 8.0
    rk4_step_s: 1.0e-5                  # eqs. 13-21: 100 substeps per 1 ms TeleGRIP cycle
    # false (default): the thesis's EQUATIONS, physically consistent: the load pressure is a state
    # carried across cycles (eq. 11), the motor rotor is the beam's base shaft (eq. 12's Jm, Bm on
    # the base, the motor velocity advancing with the beam), friction opposes motion, the
    # saturation is a cross-port relief at 1000 N m / Dm.
    # true: the thesis's CODE (hydraulic_model): PL restarts from 0 at every 1 ms call and the
    # motor velocity is never advanced inside the RK4 step, so the actuator is an algebraic torque
    # source (~42.8 N m/V - 689 N m s/rad * w) whose Coulomb term reaches the flow with the wrong
    # sign: +23 N m in the direction of motion at 0 V, which drives self-sustained end
    # oscillations (about +-0.5 deg at 2 m). A bug of the code, not a property of the test bed,
    # but the model the thesis's Tables 1-2 were produced with: the fbtb-table experiments run it
    # by default (--model thesis-code) to reproduce them, and the consistent model beside it
    # (--model consistent | both). This key is the twin's model elsewhere (the console).
    thesis_code_quirks: false
    # fast: exact zero-order hold of the coupled linear part, flow held over the cycle (shown to
    # match the 1e-5 s RK4 within 1 %, tests); rk4: the thesis's 100 RK4 substeps (slow)
    integrator: fast
    torque_limit_Nm: 1000.0             # section 3.3: saturation
    torque_deadband_Nm: 8.0             # section 3.3: below 8 N m the torque returned is zero
  step_s: 0.001                         # TeleGRIP's 1000 Hz cycle; torque held over a cycle

controller:
  Dm_m3_rad: 8.919444e-4                # code DM
  supply_pressure_Pa: 2.0684271e7       # code PS
  # Eq. 5 needs the valve coefficient. The text's 262.58 lacks the rated flow and the code's
  # CV = 6.936e-11 is 173x (= sqrt(30000)) below the plant's Cv; we use the plant's value, so
  # the feedforward asks for the flow the planned velocity needs (docs/design.md section 3).
  Cv_m3_s_V_Pa05: 1.1999e-8
  feedforward_gain: 1.0                 # code aux1 = 1
  # eqs. 6-7: code Jbeam = Mbeam l_beam^2 / 3, Mbeam = beam + platform + arm parts (427.459 kg),
  # l_beam updated to 2, 3 or 4 m as the length changes (section 2.4.2)
  inertia_mass_kg: 427.459
  inertia_lengths_m: [2.0, 3.0, 4.0]
  tunings:
    # section 2.3: the thesis's two gain sets, exactly; the same for both actuator models
    4m: {length_m: 4.0, Kp_V_rad: 268.0, Kd_V_s_rad: 3.0, aux_V_m2_N: 2.6e-8}
    2m: {length_m: 2.0, Kp_V_rad: 780.0, Kd_V_s_rad: 2.2, aux_V_m2_N: 4.0e-8}
  # What the thesis does not give is fitted per actuator model (plant.hydraulics
  # thesis_code_quirks; the experiments' --model thesis-code | consistent): the notch frequencies
  # (the "resonant frequencies of the system": the first two modes of the beam as that tuning's
  # servo holds it, experiment fbtb-modes) and the pole/zero ratio of the robust notches (code
  # aux3; filter_for_2m_beam.c is not listed), fitted so the tuned fixed-length moves rise in the
  # thesis's 4.5 s (4m) and 15.4 s (2m). The scheduled variant (ours) interpolates Kp, Kd, aux
  # between the two gain sets (the code's commented-out lines) and takes notches, the low-pass
  # pole and the inertia from its table. Its inertia is the code's Mbeam L^2/3 at the actual
  # length (427.459 kg * L^2 / 3): the rigid-body J (1231..5249 kg m^2) makes the delayed
  # acceleration feedback of eq. 7 unstable at 4 m (virtual inertia 6.5 kg m^2 > base section's).
  fits:
    # The code as run (thesis_code_quirks: true), the model the thesis's tables came from: its
    # actuator is a torque source (~42.8 N m/V - 689 N m s/rad * w), so its servo holds the base
    # softly and the held modes sit well below the clamped ones. Notches at those servo-held
    # modes, ratios 0.85 / 0.075; the scheduled variant on the nominal length, one low-pass pole
    # (0.166 Hz) at every length.
    thesis_code:
      notch_rule: servo_held
      schedule_on: nominal
      tunings:
        4m: {notch_hz: [0.195, 2.94], pole_ratio: 0.85}
        2m: {notch_hz: [0.654, 9.35], pole_ratio: 0.075}
      scheduled:
        length_m: [2.0, 2.5, 3.0, 3.5, 4.0]
        notch1_hz: [0.654, 0.467, 0.347, 0.263, 0.195]     # fbtb-modes, servo "scheduled"
        notch2_hz: [9.21, 5.90, 4.33, 3.48, 2.92]
        inertia_kg_m2: [569.9, 890.5, 1282.4, 1745.5, 2279.8]   # 427.459 kg * L^2 / 3
        pole_hz: [0.166, 0.166, 0.166, 0.166, 0.166]
    # The thesis's equations, physically consistent (thesis_code_quirks: false). Here the valve
    # drives a flow, so the actuator is a velocity source: with eq. 7's P_act read as the code
    # computes it (J th''/Dm, the rigid beam's pressure) and the thesis's aux (2.6e-8 V/Pa), the
    # PD loop (Kp Kq / Dm = 16 rad/s at 4 m) clamps the base, the beam rings on its joint dampers
    # alone (first mode 0.351 Hz, zeta 0.0002 in the loop) and a 20 -> 0 deg step left the tip
    # swinging +-64 mm with +-390 N m for minutes. Acceleration feedback cannot damp that: a
    # clamped base hardly accelerates. What can is the load pressure itself (a pressure
    # transducer across the ports): it carries the beam's elastic torque at the base, and feeding
    # it back lets the base give way to it. With pressure_gain_V_Pa = Dm / Ka, Ka = 42.58 N m/V the
    # code's actuator's torque per volt, the consistent actuator under eq. 8 holds the base as the
    # code's torque source does (first modes 0.196 / 0.655 Hz at 4 / 2 m, the thesis-code fit's
    # 0.195 / 0.654; zeta 0.052), so the thesis's Kp and Kd mean what they meant in the thesis. The
    # step's tip swing then decays below 1 mm by 30 s (README, "The test bed"). Notches at those
    # closed-loop modes (experiment fbtb-modes --model consistent), pole ratios 0.86 / 0.0775
    # fitted to the thesis's rise times; the scheduled variant on the inertia-equivalent length,
    # its pole 0.25 Hz at 2 m (below the torque limit) down to the 4m tuning's 0.1686 Hz at 4 m
    # (there it is the 4m tuning).
    consistent:
      notch_rule: closed_loop
      schedule_on: inertia_equivalent
      pressure_signal: measured
      pressure_gain_V_Pa: 2.095e-5
      tunings:
        4m: {notch_hz: [0.196, 3.088], pole_ratio: 0.86}
        2m: {notch_hz: [0.655, 10.24], pole_ratio: 0.0775}
      scheduled:
        length_m: [2.0, 2.5, 3.0, 3.5, 4.0]
        notch1_hz: [0.655, 0.467, 0.348, 0.263, 0.196]     # fbtb-modes, servo "scheduled"
        notch2_hz: [10.24, 6.291, 4.558, 3.66, 3.088]
        inertia_kg_m2: [569.9, 890.5, 1282.4, 1745.5, 2279.8]   # 427.459 kg * L^2 / 3
        pole_hz: [0.25, 0.2297, 0.2093, 0.189, 0.1686]

experiment:
  start_deg: 20.0                       # section 4.1: from 20 deg to 0 deg
  target_deg: 0.0
  duration_s: 30.0
  # TeleGRIP's planner is not described: the user commands a step (section 2.2), so we take the
  # planned trajectory as that step (quintic or cubic of move_time_s are options); the notch
  # cascade's low-pass poles then set how fast the move goes.
  profile: step
  move_time_s: 1.0
  translation_time_s: 7.0               # Table 1; Table 2 varies it
  table2_translation_times_s: [7.0, 5.0, 1.0, 0.5, 0.1]
  band: 0.05                            # 5 % rise and settling band, of the 20 deg move
