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

# ---- Node suite (issue 6): bringup ------------------------------------------------------------
# Measured pressures for shape_node: 3 chambers [1 (+y), 2 (+120 deg), 3 (+240 deg)]. No
# simulated bench: with --port the serial bridge supplies them; with --sim only shape_node runs.
bringup:
  namespace: /softarm
  nodes:
    shape_node:
      rate: 30.0               # Hz
