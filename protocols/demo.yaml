# demo: the smallest useful session, for trying the rig on the virtual robot.
#
# Two counterweight arm lengths of Model 2 (the paper's Table I counterweight,
# 0.05 kg at theta_c 1.18 rad, on a 0.17 m and a 0.10 m arm), both of which walk
# in the model at A = 0.08 m, T_set = 0.55 s. Three repetitions each, in
# randomized blocks. max_steps 12 ends each walk soon after the 8 steps that
# count as a success, so the whole session takes well under a minute.
#
#   rig validate protocols/demo.yaml
#   rig run protocols/demo.yaml --backend virtual
name: demo
description: Model 2 at two counterweight arm lengths, 3 repetitions each (virtual robot).
robot: {preset: model2}
controller: {A: 0.08, T_set: 0.55, rate_hz: 1000}
success: {min_steps: 8, track_length_m: 6.0, step_timeout_s: 1.5, max_steps: 12}
conditions:
  grid: {l_6: [0.17, 0.10]}
repetitions: 3
order: randomized-blocks
seed: 7
launch: {spread: nominal}        # a hand launch: most walk, some fall
model: {trials: 200}             # a quick prediction for the report
