# Logarithmic sine sweep in pitch for frequency characteristics (gain and phase per frequency).
/**:
  ros__parameters:
    manoeuvre:
      name: chirp_sweep
      description: pitch sweep 0.2-20 Hz, 0.5 deg
      kind: chirp
      amplitude: [0.0, 0.0, 0.0, 0.0, 0.00873, 0.0]
      frequency: 0.2          # [Hz] start
      f_end: 20.0             # [Hz] end
      duration: 22.0
      fade: 1.0
