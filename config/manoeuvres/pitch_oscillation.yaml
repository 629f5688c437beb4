# Forced oscillation in pitch: the classic dynamic-derivative test (pitch damping C_mq + C_m_alpha_dot).
/**:
  ros__parameters:
    manoeuvre:
      name: pitch_oscillation
      description: forced pitch oscillation, 4 deg at 2 Hz about home, 3 s
      kind: sine
      amplitude: [0.0, 0.0, 0.0, 0.0, 0.0698, 0.0]   # [m m m rad rad rad]: 4 deg in theta
      frequency: 2.0          # [Hz]
      duration: 3.0           # [s], fades included
      fade: 0.5               # [s] raised-cosine fade-in from home and fade-out back to it
