# paper_model1_vs_model2: the experiment of the paper's section IV.
#
# Model 1 (no counterweights) walked at most 5 steps on the real machine; with
# the counterweights of Table I (Model 2: m_c 0.05 kg on an l_6 0.17 m arm at
# theta_c 1.18 rad) about one launch in four walked more than 8 steps, and the
# best walk reached the end of the 4 m track. This protocol compares the two
# success rates: 20 launches of each, in randomized blocks (each block runs
# both models once, in a random order) so that drift in the operator's launch
# or the batteries does not favour one model.
#
# Both conditions use the same robot (the model2 preset); Model 1 is that robot
# with the counterweights removed (m_c = 0), which is exactly the model1 preset.
# The controller is Table I's: A = 0.08 m, T_set = 0.55 s.
name: paper-model1-vs-model2
description: Success of Model 1 (no counterweight) against Model 2 (Table I counterweights).
robot: {preset: model2}
controller: {A: 0.08, T_set: 0.55, rate_hz: 1000}
success: {min_steps: 8, track_length_m: 6.0, step_timeout_s: 1.5}
conditions:
  list:
    - {label: Model 1 (no counterweight), m_c: 0.0}
    - {label: Model 2 (Table I counterweight), m_c: 0.05, l_6: 0.17, theta_c: 1.18}
repetitions: 20
order: randomized-blocks
seed: 2011
launch: {spread: nominal}        # the hand launch's scatter
model: {trials: 2000}
# The paper's hypothesis, stated before its trials: the counterweights make a walk likelier.
# So Model 2 against Model 1 is one-sided (Boschloo's exact test, never less powerful than
# Fisher's one-sided); without this section the report still compares them, two-sided.
compare:
  pairs:
    - {a: Model 2 (Table I counterweight), b: Model 1 (no counterweight), alternative: greater}
report: {equivalence_margin: 0.15}   # rig and model within +-0.15 count as equivalent
