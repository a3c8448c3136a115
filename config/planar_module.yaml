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

# ---- Node suite (issue 6): bringup ------------------------------------------------------------
# Measured pressures for shape_node: 8 muscles [e1+, e1-, e2+, e2-, e3+, e3-, e4+, e4-] (the
# antagonistic pair of each edge; signed edge pressure P+ - P-). No simulated bench: with
# --port the serial bridge supplies them; with --sim only shape_node runs (pressure from a bag).
bringup:
  namespace: /softarm
  nodes:
    shape_node:
      rate: 30.0               # Hz (paper 004: shape estimate at 30 Hz)
