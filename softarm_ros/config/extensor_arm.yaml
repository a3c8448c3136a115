# Four-muscle extensor continuum arm (paper 003, sections 7-8). SI units; payload as mass [kg].
# Frame: base at the fixed end, z along the undeformed axis, azimuths from +x about z.
# Chamber/valve order: [central, m1 (90 deg), m2 (210 deg), m3 (330 deg)].
extensor:                      # the four identical 30 cm muscles
  rest_length: 0.30            # m
  diameter: 0.033              # m
  braid_angle: 1.2479104151759457  # rad (71.5 deg)
  dead_zone_pressure: 45000.0  # Pa
  correction_rate: 5.0e-6      # 1/Pa
  crossover_load: 3.5          # kg
extensor_arm:
  muscle_offset: 0.03          # m, outer muscles 3 cm from the central one
  directions_deg: [90.0, 210.0, 330.0]  # deg, bending azimuth of muscles 1, 2, 3
  onset_pressure: 80000.0      # Pa, bending starts (paper: 80 kPa)
  saturation_pressure: 520000.0  # Pa, bending constant above (paper: 520 kPa)
  bending_max: [0.9075712, -0.8168141]      # eq. 12 A(w) [rad]: 52.0 deg - 46.8 deg/kg * w
  bending_half_pressure: [200000.0, 120000.0]  # eq. 12 c(w) [Pa]
  bending_slope: [2.5]         # eq. 12 d(w)
  bending_asymmetry: [1.0]     # eq. 12 e(w)
  max_load: 0.5                # kg, payload range of eq. 12 (paper: 0-0.5 kg)
pneumatics:                    # softarm_ros.sim.pneumatics.PneumaticParams, every muscle
  pwm_frequency: 30.0          # Hz, valve PWM
  supply_pressure: 600000.0    # Pa gauge, above eq. 12's 520 kPa saturation
  volume: 2.5e-4               # m^3 per muscle (257 cm^3 at rest) plus tubing
  inlet_conductance: 4.0e-9    # m^3/(s Pa), ISO 6358 C, supply -> muscle
  exhaust_conductance: 6.0e-9  # m^3/(s Pa), ISO 6358 C, muscle -> exhaust
  step: 0.001                  # s, integration step

# ---- Node suite: the board, the simulated bench and bringup ----------------------
# Chamber/valve/sensor order: 4 muscles [central, m1 (90 deg), m2 (210 deg), m3 (330 deg)].

hardware:                      # the valve board (keys as in config/valve_board.yaml)
  valves: 4                    # one 3/2 valve per muscle, order above
  sensors: 4                   # sensor i measures the muscle of valve i
  encoders: 0
  max_pressure: 550000.0       # Pa gauge per muscle: vents above (the paper tests up to 500 kPa)
  max_duty: 1.0                # highest PWM duty the controllers may command (0..1)
  watchdog: 0.2                # s without a valid host frame -> every valve vents
  report_period: 0.0333333     # s between pressure reports (one per 30 Hz PWM period)
  pressure_full_scale: 689500.0  # Pa, 0-100 psi sensors (above the 600 kPa supply)

sim:                           # simulated bench (sim_hardware_node, ChamberBench)
  pressure_noise: 300.0        # Pa, standard deviation of one sensor reading
  oversample: 66               # readings averaged per published pressure: the valve board's
                               # period mean (one ADC reading per 0.5 ms of a 30 Hz period)

pressure_controller:           # control/pressure.py, one PI per chamber
  proportional_gain: 5.0e-6      # duty/Pa
  integral_gain: 2.5e-5          # duty/(Pa s)

bringup:                       # softarm bringup config/extensor_arm.yaml --sim
  namespace: /softarm
  nodes:                       # pressure_setpoint (Pa per muscle) -> valves -> shape in RViz
    sim_hardware_node:         # --sim; replaced by serial_bridge_node with --port DEV
      rate: 30.0               # Hz of simulated time
      time_scale: 1.0          # simulated s per wall s
      seed: 0
    # Tuned on the bench and on the board loop (30 Hz readings ~1.5 samples old): settles
    # within 1 kPa in ~2 s (1e-5 / 5e-5 limit-cycled on the board at 300 kPa; the arm's
    # 2e-5 rings on these 250 cm^3 muscles even in simulation).
    pressure_controller_node: {}
    # tip_goal (PointStamped, softarm_base) -> pressure_setpoint [central, m1, m2, m3];
    # workspace: default, a box around the model's reach (softarm_ros.ik.goal.model_workspace)
    ik_node:
      tolerance: 1.0e-3        # m, largest predicted tip error of a published solution
      # s of solver processor time per goal: a cold solve (the first goal) tries every start
      # for the least-pressure point, 77 ms median, 167 ms p99 (wall, load 5; softarm bench
      # --only models3d); the node default of 0.1 s would refuse some first goals
      deadline: 1.0
    shape_node:
      rate: 30.0               # Hz
