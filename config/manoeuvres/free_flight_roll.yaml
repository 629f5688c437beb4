# Free flight in roll (free_flight node, docs/model.md "Free flight"): the model trimmed at home and released level
# with a roll rate of 10 deg/s; the measured air damps it as it would the aircraft (its roll subsidence). Fly it with
#   stewart-lm run free_flight_roll --aero config/aero/generic_transport.yaml
/**:
  ros__parameters:
    manoeuvre:
      name: free_flight_roll
      description: roll freed, released at 10 deg/s, 4 s of free flight
      kind: free_flight
      freed: roll             # pitch | roll | yaw | plunge
      release: [0.0, 0.1745]  # [rad, rad/s]: level, 10 deg/s
      trim: 0.5               # [s] at home, the trim loads averaged
      approach: 1.0           # [s] to the release attitude (a quintic: at the release rate, no acceleration)
      settle: 0.25            # [s] held there (on at the release rate)
      duration: 4.0           # [s] of free flight
      inertia_scale: 1.0      # the emulated aircraft's inertia over the model's
      compensation: true      # the setpoints predicted over the loop's delay
      hold: 0.25              # [s] held at the end (or at a capture by the envelope guard)
      home_time: 1.0          # [s] then home (raised cosine)
      centre: [0.0, 0.0, 0.35]  # [m] platform frame: the model's moment reference
