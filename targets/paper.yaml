# The paper's claims: those a launch and disturbance model can be fitted to
# (`rig calibrate --targets paper`: claims, gait_claims), and every claim a session
# can speak to (`rig report`'s "The paper's claims" table: claims, value_claims,
# trend_claims). The format: rig/targets.py. A lab adds its own claims in a copy
# (`rig report --claims FILE`).
#
# Section IV: the same operator launched Model 1 (no counterweights) and Model 2
# (Table I's) by hand; Model 1 "could not walk more than 5 steps", Model 2 walked
# more than 8 steps with a probability of about 1/4. The paper does not say how many
# launches it made: 20 of each are assumed (the rig's paper protocol), which sets
# how strongly a claim pulls on the fit, not whether it is met.
# Table II: Model 2 / Model 1 walking speed 0.6100 / 0.5523 m/s and restored energy
# per step; these depend on the reading of Table I, not on the launch.
name: paper
source: the paper's section IV, Tables II and III, Figs. 5-8 and 13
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
# Tables II and III, each value on its own: one model's steady gait at one amplitude A.
# The paper gives no uncertainty; the tolerances (10 % of the paper's value) are this
# file's, and set what "equivalent" means in the report. Restored energy: the paper's
# "restored mechanical energy in one step", the rig's net actuator work per step (the
# model's restored_energy_j); specific resistance: that energy / (M g step length).
# Table III's header reads "Model 2 Model 1" but its first column repeats Table II's
# Model 1 values; read here as Model 1, Model 2 (as README's "The model against the
# paper" does), so its Model 1 row is probably a copy of Table II's.
value_claims:
  - {id: table2_model1_speed, what: "Model 1 walks at 0.5523 m/s (Table II)", model: 1,
     A_m: 0.08, quantity: speed_m_s, paper: 0.5523, met_if: {within_percent: 10}}
  - {id: table2_model2_speed, what: "Model 2 walks at 0.6100 m/s (Table II)", model: 2,
     A_m: 0.08, quantity: speed_m_s, paper: 0.6100, met_if: {within_percent: 10}}
  - {id: table2_model1_energy, what: "Model 1 restores 0.2076 J per step (Table II)",
     model: 1, A_m: 0.08, quantity: restored_energy_j, paper: 0.2076,
     met_if: {within_percent: 10}}
  - {id: table2_model2_energy, what: "Model 2 restores 0.2960 J per step (Table II)",
     model: 2, A_m: 0.08, quantity: restored_energy_j, paper: 0.2960,
     met_if: {within_percent: 10}}
  - {id: table2_model1_sr, what: "Model 1's specific resistance is 0.1921 (Table II)",
     model: 1, A_m: 0.08, quantity: specific_resistance, paper: 0.1921,
     met_if: {within_percent: 10}}
  - {id: table2_model2_sr, what: "Model 2's specific resistance is 0.1723 (Table II)",
     model: 2, A_m: 0.08, quantity: specific_resistance, paper: 0.1723,
     met_if: {within_percent: 10}}
  - {id: table3_model1_speed, what: "Model 1 walks at 0.5523 m/s (Table III, as Table II)",
     model: 1, A_m: 0.10, quantity: speed_m_s, paper: 0.5523, met_if: {within_percent: 10}}
  - {id: table3_model2_speed, what: "Model 2 walks at 0.9358 m/s (Table III)", model: 2,
     A_m: 0.10, quantity: speed_m_s, paper: 0.9358, met_if: {within_percent: 10}}
  - {id: table3_model1_energy, what: "Model 1 restores 0.2076 J per step (Table III, as Table II)",
     model: 1, A_m: 0.10, quantity: restored_energy_j, paper: 0.2076,
     met_if: {within_percent: 10}}
  - {id: table3_model2_energy, what: "Model 2 restores 2.9977 J per step (Table III)",
     model: 2, A_m: 0.10, quantity: restored_energy_j, paper: 2.9977,
     met_if: {within_percent: 10}}
  - {id: table3_model1_sr, what: "Model 1's specific resistance is 0.1921 (Table III, as Table II)",
     model: 1, A_m: 0.10, quantity: specific_resistance, paper: 0.1921,
     met_if: {within_percent: 10}}
  - {id: table3_model2_sr, what: "Model 2's specific resistance is 0.1260 (Table III)",
     model: 2, A_m: 0.10, quantity: specific_resistance, paper: 0.1260,
     met_if: {within_percent: 10}}
# Fig. 13 (the experiment): "increasing the counterweight length and mass, the walking
# speed gets faster", like Fig. 8 (theta_c 1.18 rad). Fig. 14 (stride per period) has no
# trend stated in the text, and its curves did not survive: no claim is made of it.
trend_claims:
  - {id: fig13_speed_rises_with_l6, what: "Speed rises with the arm length l_6 (Fig. 13)",
     quantity: speed_m_s, vary: l_6, sign: 1, theta_c_rad: 1.18}
  - {id: fig13_speed_rises_with_m_c, what: "Speed rises with the counterweight mass m_c (Fig. 13)",
     quantity: speed_m_s, vary: m_c, sign: 1, theta_c_rad: 1.18}
# Figs. 5-8 (the paper's simulations, section III.2): the sign of the change with the
# arm length l_6 at four arm angles, checked on the model (`rig calibrate --targets`,
# each reading apart; not on sessions: `rig report` reads trend_claims only). The text:
# Figs. 5 and 6 (theta_c -0.52, 0.0): "extending the length of counterweights decrease
# the walking speed and restored mechanical energy in one step in this angle range";
# Fig. 7 (0.79): "the extension of counterweights makes the walking speed and the
# restored mechanical energy in one step greater"; Fig. 8 (1.18): "significant
# improvement of walking speed, restored mechanical energy" against no counterweights
# (its curves did not survive; "rises with l_6" is read from that and from Fig. 13's
# "a tendency similar to Fig. 8; increasing the counterweight length ... the walking
# speed gets faster"). Each figure has curves for eight masses; the text gives one
# trend for all, so each reading is checked at its own Model 2's mass (m_c_kg: model2;
# a number in kg fixes it): Table I's 0.05 kg, reading B's 0.2 kg.
trend_sign_claims:
  - {id: fig5_speed_falls_with_l6, figure: Fig. 5, what: "Speed falls with l_6 at theta_c -0.52",
     quantity: speed_m_s, vary: l_6, theta_c_rad: -0.52, m_c_kg: model2, sign: -1}
  - {id: fig5_energy_falls_with_l6, figure: Fig. 5,
     what: "Restored energy falls with l_6 at theta_c -0.52", quantity: restored_energy_j,
     vary: l_6, theta_c_rad: -0.52, m_c_kg: model2, sign: -1}
  - {id: fig6_speed_falls_with_l6, figure: Fig. 6, what: "Speed falls with l_6 at theta_c 0",
     quantity: speed_m_s, vary: l_6, theta_c_rad: 0.0, m_c_kg: model2, sign: -1}
  - {id: fig6_energy_falls_with_l6, figure: Fig. 6,
     what: "Restored energy falls with l_6 at theta_c 0", quantity: restored_energy_j,
     vary: l_6, theta_c_rad: 0.0, m_c_kg: model2, sign: -1}
  - {id: fig7_speed_rises_with_l6, figure: Fig. 7, what: "Speed rises with l_6 at theta_c 0.79",
     quantity: speed_m_s, vary: l_6, theta_c_rad: 0.79, m_c_kg: model2, sign: 1}
  - {id: fig7_energy_rises_with_l6, figure: Fig. 7,
     what: "Restored energy rises with l_6 at theta_c 0.79", quantity: restored_energy_j,
     vary: l_6, theta_c_rad: 0.79, m_c_kg: model2, sign: 1}
  - {id: fig8_speed_rises_with_l6, figure: Fig. 8, what: "Speed rises with l_6 at theta_c 1.18",
     quantity: speed_m_s, vary: l_6, theta_c_rad: 1.18, m_c_kg: model2, sign: 1}
  - {id: fig8_energy_rises_with_l6, figure: Fig. 8,
     what: "Restored energy rises with l_6 at theta_c 1.18", quantity: restored_energy_j,
     vary: l_6, theta_c_rad: 1.18, m_c_kg: model2, sign: 1}
# How the model's signs are read: the gait branch followed by continuation as
# sim_model/sweep.py does (Model 2's mass ramped in at l_6 = 0, then the arm lengthened
# at most step_m per Newton solve) at l_6_points evenly from l_6_from_m to l_6_to_m
# (MODEL-NOTES' 0 .. 0.22 m); the sign of the least-squares slope over the points that
# walk (a branch that ends early counts for what it shows up to there); a change over
# the walked range within flat_within_percent of the largest value is flat (0: not met).
trend_sweep:
  l_6_from_m: 0.0
  l_6_to_m: 0.22
  l_6_points: 12
  step_m: 0.01
  flat_within_percent: 0.1
# The launch and disturbance shared by both models, searched on this grid: the
# nominal launch spread's sigmas times launch_scale, a bias on the stance leg's rate,
# and Gaussian changes of both legs' rates at every heel strike.
search:
  launch_scale: [0.5, 1.0, 2.0, 3.0]
  launch_bias_dtheta_1_rad_s: [-0.8, -0.4, 0.0, 0.4]
  kick_sigma_rad_s: [0.0, 0.05, 0.15, 0.3, 0.5]
