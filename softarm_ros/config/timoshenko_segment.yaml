# Three-chamber hydraulic soft segment modelled as a 3-D Timoshenko beam (paper 001,
# Lindenroth et al.). SI units. Frame: z along the undeformed axis, chamber 1 at +y.
timoshenko:
  length: 0.045              # m, deflated segment length (paper: about 45 mm)
  diameter: 0.025            # m, outer diameter of the solid silicone section (paper: 25 mm)
  youngs_modulus: 100000.0   # Pa, silicone rubber E (not in the paper; Ecoflex-class assumed)
  shear_modulus: 33333.3     # Pa, G = E / 3 (incompressible rubber, nu = 0.5)
  shear_factor: 1.1111111    # 1, Timoshenko alpha: shear area A/alpha (Cowper, solid circle, nu = 0.5)
  chamber_radius: 0.007      # m, chamber axis to centre line (paper: 7 mm, chambers 120 deg apart)
  chamber_area: 2.8274e-05   # m^2, end surface of one chamber (6 mm bore; not in the paper)
  max_pressure: 160000.0     # Pa, top of the linear actuation range (paper: 0-160 kPa)
  elements: 1                # 1, default element count: 1 = the paper's single element

# ---- Node suite: the valves, the board, the simulated bench and bringup ----------
# Chamber/valve/sensor order: [1 (+y), 2 (+120 deg), 3 (+240 deg)]. Paper 001 drives the
# chambers hydraulically; the simulated bench uses the project's PWM valves and air chambers
# instead (the model only sees the chamber pressures). The model accepts 0..160 kPa: the supply
# lies above that range; the board's vent limit, 145 kPa, keeps the chambers inside it: at full
# duty the once-per-report over-pressure vent lets a chamber reach 157.8 kPa (reports ~152 kPa).

pneumatics:                    # softarm_ros.sim.pneumatics.PneumaticParams, every chamber
  pwm_frequency: 30.0          # Hz, valve PWM
  supply_pressure: 200000.0    # Pa gauge, above the model's 160 kPa linear range
  volume: 5.0e-6               # m^3, one 6 mm x 45 mm chamber (1.3 cm^3) plus tubing
  inlet_conductance: 1.0e-10   # m^3/(s Pa), ISO 6358 C, supply -> chamber (90 % fill in ~0.35 s)
  exhaust_conductance: 1.0e-10 # m^3/(s Pa), ISO 6358 C, chamber -> exhaust
  step: 0.001                  # s, integration step (sub-step PWM edges)

hardware:                      # the valve board (keys as in config/valve_board.yaml)
  valves: 3                    # one 3/2 valve per chamber, order above
  sensors: 3                   # sensor i measures the chamber of valve i
  encoders: 0
  max_pressure: 145000.0       # Pa gauge per chamber: vents above (see above)
  max_duty: 1.0                # highest PWM duty the controllers may command (0..1)
  watchdog: 0.2                # s without a valid host frame -> every valve vents
  report_period: 0.0333333     # s between pressure reports (one per 30 Hz PWM period)
  pressure_full_scale: 206800.0  # Pa, 0-30 psi sensors (above the 200 kPa supply)

sim:                           # simulated bench (sim_hardware_node, ChamberBench)
  pressure_noise: 300.0        # Pa, standard deviation of one sensor reading
  oversample: 66               # readings averaged per published pressure: the valve board's
                               # period mean (one ADC reading per 0.5 ms of a 30 Hz period)

pressure_controller:           # control/pressure.py, one PI per chamber: settles within 1 kPa
                               # in ~2 s on sim and board alike
  proportional_gain: 1.0e-5      # duty/Pa
  integral_gain: 5.0e-5          # duty/(Pa s)

bringup:                       # softarm bringup config/timoshenko_segment.yaml --sim
  namespace: /softarm
  nodes:                       # pressure_setpoint (Pa per chamber) -> valves -> shape in RViz
    sim_hardware_node:         # --sim; replaced by serial_bridge_node with --port DEV
      rate: 30.0               # Hz of simulated time
      time_scale: 1.0          # simulated s per wall s
      seed: 0
    # PI tuned for the board loop too (30 Hz readings ~1.5 samples old: period mean plus
    # publish tick); the arm's 2e-5 / 1e-4 limit-cycled there by +-30 kPa (planar).
    pressure_controller_node: {}
    # tip_goal (PointStamped, softarm_base) -> pressure_setpoint [chamber_1, chamber_2, chamber_3];
    # workspace: default, a box around the model's reach (softarm_ros.ik.goal.model_workspace)
    ik_node:
      tolerance: 5.0e-4        # m, largest predicted tip error of a published solution
    shape_node:
      rate: 30.0               # Hz
