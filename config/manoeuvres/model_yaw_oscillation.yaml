# Forced yaw oscillation of the wind-tunnel model about its moment reference (config/aero/*.yaml:
# moment_reference [0, 0, 0.35] m): the dynamic-derivative test of the yaw axis, run wind off and wind on,
# then stewart-lm derivatives (README, "Wind-tunnel test").
/**:
  ros__parameters:
    manoeuvre:
      name: model_yaw_oscillation
      description: forced yaw oscillation of the model, 4 deg at 2 Hz about its moment reference, 4 s
      kind: sine
      amplitude: [0.0, 0.0, 0.0, 0.0, 0.0, 0.0698]   # [m m m rad rad rad]: 4 deg in psi
      frequency: 2.0          # [Hz]
      duration: 4.0           # [s], fades included: 3 s = 6 whole periods at full amplitude
      fade: 0.5               # [s]
      centre: [0.0, 0.0, 0.35]  # [m] platform frame: the model's moment reference
