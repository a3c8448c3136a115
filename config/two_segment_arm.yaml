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

# A `bringup` section (nodes and parameters of this robot) is added by the node-suite issue.
