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
pneumatics:
  supply_pressure: 600000.0    # Pa gauge
  volume: 2.5e-4               # m^3 per muscle
  inlet_conductance: 4.0e-9    # m^3/(s Pa)
  exhaust_conductance: 6.0e-9  # m^3/(s Pa)
  step: 0.001                  # s

# ---- Node suite (issue 6): bringup ------------------------------------------------------------
# Measured pressures for shape_node: 4 muscles [central, m1, m2, m3]. No simulated bench: with
# --port the serial bridge supplies them; with --sim only shape_node runs.
bringup:
  namespace: /softarm
  nodes:
    shape_node:
      rate: 30.0               # Hz
