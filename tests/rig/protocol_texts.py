"""Protocol texts that several test modules run (a module, not a test: conftest.py and the
tests import it alike)."""

from __future__ import annotations


def two_conditions(repetitions: int) -> str:
    """On the virtual robot, noise off: one condition walks, the other falls."""
    return f"""
name: runner-test
robot: {{preset: model2}}
controller: {{A: 0.08, T_set: 0.55, rate_hz: 1000}}
success: {{min_steps: 4, track_length_m: 4.0, step_timeout_s: 1.0, max_steps: 5}}
conditions:
  list:
    - {{m_c: 0.05, l_6: 0.17, label: walks}}
    - {{m_c: 1.0, l_6: 0.3, label: falls}}
repetitions: {repetitions}
order: sequential
seed: 3
launch: {{spread: none}}
virtual: {{length_noise_m: 0.0, angle_noise_rad: 0.0, rate_noise_rad_s: 0.0}}
"""
