# The example campaign: pitch at three incidences x three reduced frequencies, plunge at the same incidences (to
# separate Cm_q from Cm_alpha_dot), and one multi-sine; every point wind on with its own tare.
#   stewart-lm campaign run pitch_incidence_sweep --out out/campaign --jobs 2
#   stewart-lm campaign reduce out/campaign --jobs 2
# Incidences 0, 6 and 12 deg: each between two incidences of the aero file's tables, where a 2 deg swing measures
# the table's value (aero_params). Frequencies as k = w c / 2V: 1, 2 and 3 Hz at 40 m/s.
campaign:
  name: pitch_incidence_sweep
  description: pitch at 0, 6, 12 deg x k 0.0157, 0.0314, 0.0471; plunge at k 0.0471; a pitch multi-sine at 0 deg
  aero: aero/high_alpha_transport.yaml
  tares: per_point
  cycles: 6
  fade: 0.5
  sets:
    - axis: pitch
      incidence: [0.0, 0.10472, 0.20944]     # [rad]: 0, 6, 12 deg
      amplitude: [0.034907]                  # [rad]: 2 deg
      reduced_frequency: [0.015708, 0.031416, 0.047124]
    - axis: plunge
      incidence: [0.0, 0.10472, 0.20944]
      amplitude: [0.02]                      # [m]: the angle of attack swings 0.54 deg
      reduced_frequency: [0.047124]
      cycles: 12
    - axis: pitch
      incidence: [0.0]
      amplitude: [0.05236]                   # [rad]: 3 deg, 1 deg each
      frequencies: [1.0, 2.0, 3.0]           # [Hz]: a multi-sine
