# virtual_paper_lab: the paper's section IV experiment on a virtual robot that is not
# its model, for trying out `rig calibrate` as a lab would.
#
# The robot's operator launches with more scatter than the model's nominal spread and
# a bias, and every heel strike changes the legs' rates a little (a floor that gives,
# a switch that closes late): the hidden truth below, which the host, the model and
# `rig calibrate` never read (it is kept in the session's virtual_truth.yaml).
#
#   rig run protocols/virtual_paper_lab.yaml --out sessions/lab --auto --no-dashboard
#   rig calibrate sessions/lab --fit launch,disturbance --holdout 3 -o sessions/lab/calibration.yaml
#   rig report sessions/lab --calibration sessions/lab/calibration.yaml
#
# Condition 3 (the short arm) is held out of the fit: its calibrated prediction is a
# test of the calibration, which the report marks.
name: virtual-paper-lab
description: Model 1 against Model 2 on a virtual robot with a hidden launch and disturbance.
robot: {preset: model2}
controller: {A: 0.08, T_set: 0.55, rate_hz: 1000}
success: {min_steps: 8, track_length_m: 6.0, step_timeout_s: 1.5, max_steps: 8}
conditions:
  list:
    - {label: Model 1 (no counterweight), m_c: 0.0}
    - {label: Model 2 (Table I counterweight), m_c: 0.05, l_6: 0.17, theta_c: 1.18}
    - {label: Model 2 short arm, m_c: 0.05, l_6: 0.10, theta_c: 1.18}
repetitions: 20
order: randomized-blocks
seed: 2011
launch: {spread: nominal}
model: {trials: 2000}
virtual:
  truth:
    launch:
      sigma_theta_1_rad: 0.05
      sigma_dtheta_1_rad_s: 0.4
      sigma_dtheta_2_rad_s: 0.8
      mean_theta_1_rad: 0.015
      mean_dtheta_1_rad_s: 0.15
      mean_dtheta_2_rad_s: -0.25
    disturbance: {sigma_dtheta_1_rad_s: 0.06, sigma_dtheta_2_rad_s: 0.12}
