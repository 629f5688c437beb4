# The business-jet model of generic_transport.yaml with its coefficients over incidence (aero_params: tables at
# alpha_table, linear between, held beyond; the static curves CZ(alpha) and Cm(alpha) the integrals of their
# slopes), for a test campaign to find: static stability that weakens with incidence (Cm_alpha from -0.44 to
# +0.05 per rad: a nonlinear, pitch-up Cm(alpha)), pitch damping (Cm_q, Cm_alpha_dot) that falls off above 3 deg,
# lift slope and roll damping that fall towards the stall, drag that rises. The low-incidence values are
# generic_transport's; how they fall off is ours, of the shape such tables have (not one aircraft's data).
#   stewart-lm campaign run pitch_incidence_sweep --out out/campaign
/**:
  ros__parameters:
    aero:
      airspeed: 40.0
      air_density: 1.225
      reference_area: 0.2
      reference_chord: 0.2
      reference_span: 1.0
      moment_reference: [0.0, 0.0, 0.35]
      model_mass: 8.0
      model_inertia: [0.5, 0.3, 0.8]
      #            alpha: -6 deg   -3      3        9        15       21
      alpha_table: [-0.10472, -0.05236, 0.05236, 0.15708, 0.26180, 0.36652]   # [rad]
      CX_0: [-0.03, -0.03, -0.03, -0.05, -0.09, -0.14]
      CZ_0: -0.28
      Cm_0: 0.0
      CZ_alpha: [-5.16, -5.16, -5.16, -4.8, -3.5, -2.0]
      Cm_alpha: [-0.45, -0.44, -0.42, -0.30, -0.10, 0.05]
      Cm_q: [-7.04, -7.04, -7.04, -6.0, -3.5, -2.0]
      Cm_alpha_dot: [-3.7, -3.7, -3.7, -3.2, -2.0, -1.0]
      CY_beta: -0.73
      Cl_beta: -0.077
      Cn_beta: 0.164
      Cl_p: [-0.344, -0.344, -0.344, -0.30, -0.20, -0.12]
      Cl_r: 0.1
      Cn_p: -0.02
      Cn_r: -0.193
      balance_force_noise: 0.2
      balance_moment_noise: 0.02
      balance_force_resolution: 0.01
      balance_moment_resolution: 0.001
