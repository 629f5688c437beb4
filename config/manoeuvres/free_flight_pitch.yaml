# Free flight in pitch (free_flight node, docs/model.md "Free flight"): the model trimmed at home, brought to 3 deg
# nose up and released; the measured air moves it as it would move the aircraft (its short period). Fly it with
#   stewart-lm run free_flight_pitch --aero config/aero/generic_transport.yaml
/**:
  ros__parameters:
    manoeuvre:
      name: free_flight_pitch
      description: pitch freed, released from 3 deg, 5 s of free flight
      kind: free_flight
      freed: pitch            # pitch | roll | yaw | plunge
      release: [0.05236, 0.0] # [rad, rad/s]: 3 deg, at rest
      trim: 0.5               # [s] at home, the trim loads averaged
      approach: 1.0           # [s] to the release attitude (a quintic: at the release rate, no acceleration)
      settle: 0.25            # [s] held there (on at the release rate)
      duration: 5.0           # [s] of free flight
      inertia_scale: 1.0      # the emulated aircraft's inertia over the model's
      compensation: true      # the setpoints predicted over the loop's delay
      hold: 0.25              # [s] held at the end (or at a capture by the envelope guard)
      home_time: 1.0          # [s] then home (raised cosine)
      centre: [0.0, 0.0, 0.35]  # [m] platform frame: the model's moment reference
