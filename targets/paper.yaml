# The paper's claims that a launch and disturbance model can be fitted to
# (`rig calibrate --targets paper`; the format: rig/targets.py).
#
# Section IV: the same operator launched Model 1 (no counterweights) and Model 2
# (Table I's) by hand; Model 1 "could not walk more than 5 steps", Model 2 walked
# more than 8 steps with a probability of about 1/4. The paper does not say how many
# launches it made: 20 of each are assumed (the rig's paper protocol), which sets
# how strongly a claim pulls on the fit, not whether it is met.
# Table II: Model 2 / Model 1 walking speed 0.6100 / 0.5523 m/s and restored energy
# per step; these depend on the reading of Table I, not on the launch.
name: paper
source: the paper's section IV and Table II
readings: [table_i, b]          # sim_model.params.READINGS: (Model 1, Model 2) preset pairs
claims:
  - id: model1_at_most_5_steps
    what: Model 1 never walked more than 5 steps
    model: 1
    more_than_steps: 5
    paper: 0.0
    trials: 20
    met_if: {at_most: 0.05}
  - id: model2_beyond_8_steps_a_quarter
    what: Model 2 walked more than 8 steps in about a quarter of the launches
    model: 2
    more_than_steps: 8
    paper: 0.25
    trials: 20
    met_if: {between: [0.15, 0.35]}
gait_claims:
  - id: table2_speed_ratio
    what: Model 2 walks 10.4 % faster than Model 1 (Table II)
    ratio: speed_m_s
    paper: 1.104
    met_if: {between: [1.05, 1.16]}
  - id: table2_restored_energy_ratio
    what: Model 2 restores 1.43 x Model 1's energy per step (Table II)
    ratio: restored_energy_j
    paper: 1.43
    met_if: {between: [1.2, 1.7]}
# The launch and disturbance shared by both models, searched on this grid: the
# nominal launch spread's sigmas times launch_scale, a bias on the stance leg's rate,
# and Gaussian changes of both legs' rates at every heel strike.
search:
  launch_scale: [0.5, 1.0, 2.0, 3.0]
  launch_bias_dtheta_1_rad_s: [-0.8, -0.4, 0.0, 0.4]
  kick_sigma_rad_s: [0.0, 0.05, 0.15, 0.3, 0.5]
