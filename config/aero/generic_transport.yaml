# A generic business-jet wind-tunnel model on the platform's sting (docs/model.md, "The model in the wind tunnel").
#   stewart-lm run pitch_oscillation_model --aero config/aero/generic_transport.yaml [--wind-off]
#   ros2 run stewart_lm <exe> --ros-args --params-file config/platform.yaml --params-file config/aero/generic_transport.yaml
# Coefficients: Cm_alpha, Cm_alpha_dot, Cm_q, Cl_p, Cn_r, Cl_beta, Cn_beta and CZ_alpha are the light business-jet
# set of a flight-dynamics textbook data appendix (airplane data tables as in Roskam, Airplane Flight Dynamics and
# Automatic Flight Controls, Part I, Appendix B), quoted here as our requirements quoted them, not checked
# against the book on this machine; CX_0, CZ_0, CY_beta, Cl_r and Cn_p are typical values of the same class,
# chosen here. Per radian; rate terms nondimensional with c/2V (pitch) and b/2V (roll, yaw); body axes x
# forward into the wind, y right, z down; alpha and Cm nose-up positive. The geometry, mass and speed are
# ours: a ~1 m span model in a low-speed tunnel.
/**:
  ros__parameters:
    aero:
      airspeed: 40.0              # [m/s] 0 = wind off (the inertial tare run), or --wind-off
      air_density: 1.225          # [kg/m^3]
      reference_area: 0.2         # S [m^2]
      reference_chord: 0.2        # c [m] (mean aerodynamic chord)
      reference_span: 1.0         # b [m]
      moment_reference: [0.0, 0.0, 0.35]  # [m] platform frame: on the sting, 0.35 m above the platform origin
      model_mass: 8.0             # [kg], its centre of mass at the moment reference
      model_inertia: [0.5, 0.3, 0.8]      # [kg m^2] Ixx, Iyy, Izz about the moment reference, body axes
      CX_0: -0.03
      CZ_0: -0.28
      Cm_0: 0.0
      CZ_alpha: -5.16
      Cm_alpha: -0.43
      Cm_q: -7.04
      Cm_alpha_dot: -3.7
      CY_beta: -0.73
      Cl_beta: -0.077
      Cn_beta: 0.164
      Cl_p: -0.344
      Cl_r: 0.1
      Cn_p: -0.02
      Cn_r: -0.193
      balance_force_noise: 0.2        # [N] rms per component (a 0.1 % class balance of ~200 N range)
      balance_moment_noise: 0.02      # [N m] rms per component
      balance_force_resolution: 0.01  # [N]
      balance_moment_resolution: 0.001  # [N m]
