# Square planar soft module of four antagonistic muscle sets (paper 004, curve-parametric
# model with a Bezier surface). SI units. Frame: joint 1, z up, x along edge 1.
planar_module:
  edge_length: 0.175         # m, length of each muscle set / edge (paper: 175 mm)
  muscle_offset: 0.017       # m, muscle centre line to the neutral plane (paper: 17 mm)
  dead_zone: 50000.0         # Pa, no extension below this pressure (paper: 0.5 bar)
  max_pressure: 300000.0     # Pa, top of the muscle pressure range (paper: 3 bar)
  # eq. 2 as published: extension l [mm] = polynomial in p [bar], highest power first
  extension_polynomial_bar_mm: [5.25, -35.69, 73.69, -22.56, 1.36]
  corners: shear             # 'shear' (in-plane corner angles at joints 2, 4) or 'paper' (eq. 5-6 only)
  edge_samples: 100          # 1, points per edge for the Bezier fits (eq. 11)
  surface_grid: 20           # 1, n of the n x n surface samples (eq. 14)
  residual_tolerance: 1.0e-9 # m, loop-closure residual accepted as closed
  newton_iterations: 30      # 1, Newton steps on the loop closure before the scipy fallbacks

# ---- Node suite: the valves, the board, the simulated bench and bringup ----------
# Chamber/valve/sensor order: 8 muscles [e1+, e1-, e2+, e2-, e3+, e3-, e4+, e4-], the
# antagonistic pair of each edge; shape_node reads the signed edge pressure P+ - P-. The model
# accepts muscle pressures in 0..max_pressure (0-3 bar, paper 004), but eq. 1-3 give a bending
# angle phi = l / r of pi, the loop's limit, already at 296.6 kPa. The supply lies above the
# range; the board's vent limit, 280 kPa, keeps every reading below 296.6 kPa: at full duty the
# once-per-report over-pressure vent lets a muscle reach 293.6 kPa (reports up to ~287 kPa).

pneumatics:                    # softarm_ros.sim.pneumatics.PneumaticParams, every muscle
  pwm_frequency: 30.0          # Hz, valve PWM (paper 002's valves)
  supply_pressure: 320000.0    # Pa gauge (3.2 bar regulator): just above the 3 bar top of eq. 2
  volume: 25.0e-6              # m^3, one 175 mm muscle (~20 cm^3) plus tubing
  inlet_conductance: 5.0e-10   # m^3/(s Pa), ISO 6358 C, supply -> muscle (90 % fill in ~0.4 s)
  exhaust_conductance: 5.0e-10 # m^3/(s Pa), ISO 6358 C, muscle -> exhaust
  step: 0.001                  # s, integration step (sub-step PWM edges)

hardware:                      # the valve board (keys as in config/valve_board.yaml)
  valves: 8                    # one 3/2 valve per muscle, order above (protocol limit: 8)
  sensors: 8                   # sensor i measures the muscle of valve i (8 ADC inputs: a Mega)
  encoders: 0
  max_pressure: 280000.0       # Pa gauge per muscle: vents above (phi < pi, see above)
  max_duty: 1.0                # highest PWM duty the controllers may command (0..1)
  watchdog: 0.2                # s without a valid host frame -> every valve vents
  report_period: 0.0333333     # s between pressure reports (one per 30 Hz PWM period)
  pressure_full_scale: 413700.0  # Pa, 0-60 psi sensors (above the 320 kPa supply)

sim:                           # simulated bench (sim_hardware_node, ChamberBench)
  pressure_noise: 300.0        # Pa, standard deviation of one sensor reading
  oversample: 66               # readings averaged per published pressure: the valve board's
                               # period mean (one ADC reading per 0.5 ms of a 30 Hz period)

pressure_controller:           # control/pressure.py, one PI per chamber: settles within 1 kPa
                               # in ~2 s on sim and board alike
  proportional_gain: 1.0e-5      # duty/Pa
  integral_gain: 5.0e-5          # duty/(Pa s)

bringup:                       # softarm bringup config/planar_module.yaml --sim
  namespace: /softarm
  nodes:                       # pressure_setpoint (Pa per muscle) -> valves -> shape in RViz
    sim_hardware_node:         # --sim; replaced by serial_bridge_node with --port DEV
      rate: 30.0               # Hz of simulated time
      time_scale: 1.0          # simulated s per wall s
      seed: 0
    # PI tuned for the board loop too (30 Hz readings ~1.5 samples old: period mean plus
    # publish tick); the arm's 2e-5 / 1e-4 limit-cycled there by +-30 kPa (planar).
    pressure_controller_node: {}
    shape_node:
      rate: 30.0               # Hz (paper 004: shape estimate at 30 Hz)
