# Two-segment planar arm of paper 000 (Skorina & Onal), Fig. 4: two 60 mm bending actuators in
# series with a 22 mm stiff interface, a 0.294 N dead load at the tip. SI units throughout.
#
# The paper gives E (calibrated, 75 kPa) and the chamber area table, but not the second moment
# of area I nor the chamber moment arm w. Chosen here (docs/models.md, paper 000):
#   I = 3.0e-8 m^4 -- effective bending section of the silicone body with its thread wrap and
#                     constraint layer, equal to a 25 mm x 24.3 mm solid rectangle (b h^3 / 12);
#                     E I = 2.25e-3 N m^2.
#   w = 8 mm       -- centroid of a ~10 mm chamber to the central constraint layer.
# With these, 3 psi bends one 60 mm segment by 22 deg, 6 psi by 55 deg and 9 psi by 95 deg
# (eqs. 3-4: theta = p A(p) w L / (E I)), "tens of degrees at a few psi" as in the figures, and
# the 0.294 N load (P L^2 / E I = 2.6 for the whole arm) visibly droops the unpowered arm.

arm:
  segments:
    - &segment
      length: 0.060              # m, one bending actuator
      youngs_modulus: 75.0e+3    # Pa, calibrated in paper 000 Sec. III-A
      second_moment: 3.0e-8      # m^4, chosen (see above)
      moment_arm: 0.008          # m, chamber centroid to neutral axis, chosen (see above)
      chamber_area:              # paper 000 Sec. III-B: 65 mm^2 at 0 psi -> 125 mm^2 at 9 psi
        pressures: [0.0, 62052.8]    # Pa (0 and 9 psi); linear in between, clamped outside
        areas: [65.0e-6, 125.0e-6]   # m^2
      subsegments: 40            # constant-curvature arcs per segment
    - *segment
  interface_length: 0.022        # m, stiff section between the actuators (rigid link)
  dead_load: [0.0, -0.294]       # N, base frame: 30 g weight over a pulley, toward -y
  max_pressure: 62052.8          # Pa (9 psi), |signed pressure| limit for IK, top of area table


# ---- Node suite: the valves, the board, the simulated bench and bringup ----------
# Chamber order [seg1_A, seg1_B, seg2_A, seg2_B]; segment k's signed pressure is P_kA - P_kB.

pneumatics:                      # softarm_ros.sim.pneumatics.PneumaticParams, every chamber
  pwm_frequency: 30.0            # Hz, valve PWM (paper 002)
  supply_pressure: 100.0e+3      # Pa gauge, regulator; above hardware.max_pressure
  volume: 10.0e-6                # m^3, chamber (60 mm x ~120 mm^2) plus tubing
  inlet_conductance: 1.0e-10     # m^3/(s Pa), ISO 6358 C, supply -> chamber
  exhaust_conductance: 1.0e-10   # m^3/(s Pa), ISO 6358 C, chamber -> exhaust

hardware:                        # the valve board (keys as in config/valve_board.yaml)
  valves: 4                      # [seg1_A, seg1_B, seg2_A, seg2_B]
  sensors: 4                     # one pressure sensor per chamber
  max_pressure: 70.0e+3          # Pa gauge per chamber: above it the chamber vents
  max_duty: 1.0                  # highest PWM duty the controllers may command (0..1)
  watchdog: 0.2                  # s without a valid host frame -> every valve vents
  report_period: 0.0333333       # s between pressure reports (one per 30 Hz PWM period)

sim:                             # simulated bench (sim_hardware_node)
  mechanical_time_constant: 0.1  # s, lag from chamber pressure to arm shape
  pressure_noise: 300.0          # Pa, standard deviation of one sensor reading
  angle_noise: 1.0e-3            # rad, tip IMU noise
  oversample: 66                 # readings averaged per published pressure: the valve board's
                                 # period mean (one ADC reading per 0.5 ms of a 30 Hz period)

pressure_controller:           # control/pressure.py, one PI per chamber
  proportional_gain: 2.0e-5      # duty/Pa
  integral_gain: 1.0e-4          # duty/(Pa s)

bringup:                         # softarm bringup config/two_segment_arm.yaml --sim
  namespace: /softarm
  nodes:                         # node name -> parameters (defaults from the sections above)
    sim_hardware_node:           # --sim; replaced by serial_bridge_node with --port DEV
      rate: 30.0                 # Hz of simulated time
      time_scale: 1.0            # simulated s per wall s
      seed: 0
    pressure_controller_node: {}
    ik_node:
      workspace: [-0.05, 0.16, -0.14, 0.13]   # m, accepted goal box [x_min, x_max, y_min, y_max]
      tolerance: 1.0e-3          # m, largest predicted tip error of a published solution
    shape_node:
      rate: 30.0                 # Hz
