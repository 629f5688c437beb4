# The balance without noise or quantisation (an overlay, after an aero file): what a free flight's removal of the
# model's weight and inertia leaves alone, without the balance's own noise (docs/model.md, "Free flight").
#   stewart-lm run free_flight_pitch --aero config/aero/generic_transport.yaml --wind-off --params-file config/aero/ideal_balance.yaml
/**:
  ros__parameters:
    aero:
      balance_force_noise: 0.0
      balance_moment_noise: 0.0
      balance_force_resolution: 0.0
      balance_moment_resolution: 0.0
