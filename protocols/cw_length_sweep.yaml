# cw_length_sweep: counterweight arm length at several masses (the paper's Figs. 13-14).
#
# The paper measured walking speed (Fig. 13) and stride length (Fig. 14) while
# changing the counterweights' length, and saw the trend of its Fig. 8: longer
# and heavier counterweights walk faster. Its text does not give the values, so
# this grid takes DESIGN.md's (0.5 and 1.0 kg on 0.05, 0.10 and 0.17 m arms, at
# Fig. 8's best angle theta_c = 1.18 rad) and adds Table I's 0.05 kg, which walks
# in our model. At A = 0.08 m and T_set = 0.55 s the model has no gait with 0.5 kg
# or more on the longer arms; those conditions are expected to fail, which is
# what the report's model prediction will say too.
#
# 3 masses x 3 lengths = 9 conditions, 20 repetitions each (180 trials), in
# randomized blocks; the grid's first key (m_c) varies slowest in the condition
# numbering.
name: cw-length-sweep
description: Walking speed and success against counterweight arm length, at three masses.
robot: {preset: model2}
controller: {A: 0.08, T_set: 0.55, rate_hz: 1000}
success: {min_steps: 8, track_length_m: 6.0, step_timeout_s: 1.5}
conditions:
  grid:
    m_c: [0.05, 0.5, 1.0]          # kg, each leg
    l_6: [0.05, 0.10, 0.17]        # m, from the hip
    theta_c: [1.18]                # rad, from the upward leg axis, forward
repetitions: 20
order: randomized-blocks
seed: 7
launch: {spread: nominal}
model: {trials: 2000}
# Each arm length against the shortest, per mass (the trend of Figs. 13-14 as contrasts),
# Holm-corrected together in the report's "Conditions compared".
compare:
  trends:
    - {vary: l_6, reference: lowest}
