"""The launch and the walk's own disturbances: what a hand and a floor do to the model.

In the experiment the walker is placed and pushed by hand, so its first state scatters
around the gait it should join. ``LaunchDistribution`` models that scatter as
independent Gaussian errors on the post-impact state's angle and rates around the
limit cycle, with a mean offset (a hand that pushes a little too hard, every time).
``StepDisturbance`` is what happens at every heel strike after it: the reset's timing,
the actuator's tracking and an uneven floor all change the post-impact rates by a
little, so that a walk can fall at any step, not only at the launch. Kept apart from
the Monte Carlo (numpy only), so that a protocol is checked without loading the
compiled model.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    import numpy as np

    from sim_model.hybrid import GaitState


@dataclass(frozen=True)
class LaunchDistribution:
    """The launch error around the limit-cycle state: standard deviations and means."""

    sigma_theta_1_rad: float = 0.03
    sigma_dtheta_1_rad_s: float = 0.25
    sigma_dtheta_2_rad_s: float = 0.5
    mean_theta_1_rad: float = 0.0
    """Mean offset of the stance angle from the centre's (the hand's bias)."""
    mean_dtheta_1_rad_s: float = 0.0
    mean_dtheta_2_rad_s: float = 0.0

    def sample(self, centre: GaitState, rng: np.random.Generator) -> GaitState:
        from sim_model.hybrid import GaitState

        e = rng.standard_normal(3)
        return GaitState(
            theta_1_rad=centre.theta_1_rad + self.mean_theta_1_rad + self.sigma_theta_1_rad * e[0],
            l_1_m=centre.l_1_m,
            l_2_m=centre.l_2_m,
            dtheta_1_rad_s=centre.dtheta_1_rad_s
            + self.mean_dtheta_1_rad_s
            + self.sigma_dtheta_1_rad_s * e[1],
            dtheta_2_rad_s=centre.dtheta_2_rad_s
            + self.mean_dtheta_2_rad_s
            + self.sigma_dtheta_2_rad_s * e[2],
            tau0_s=centre.tau0_s,
        )


@dataclass(frozen=True)
class StepDisturbance:
    """Independent Gaussian changes of the two legs' angular rates at every heel strike
    (after the impact), standard deviations in rad/s. Zero: the model's ideal walk."""

    sigma_dtheta_1_rad_s: float = 0.0
    """On the new stance leg's rate."""
    sigma_dtheta_2_rad_s: float = 0.0
    """On the new swing leg's rate."""

    @property
    def active(self) -> bool:
        return self.sigma_dtheta_1_rad_s > 0.0 or self.sigma_dtheta_2_rad_s > 0.0

    def draw(self, rng: np.random.Generator, n_steps: int) -> np.ndarray:
        """(n_steps, 2) rate changes, one row per heel strike, from ``rng``'s next numbers
        (drawn after the launch's, so a launch is the same with or without them)."""
        e = rng.standard_normal((n_steps, 2))
        e[:, 0] *= self.sigma_dtheta_1_rad_s
        e[:, 1] *= self.sigma_dtheta_2_rad_s
        return e


NO_DISTURBANCE = StepDisturbance()


#: Named spreads, as protocols write them (``launch: {spread: nominal}``).
SPREADS: dict[str, LaunchDistribution] = {
    "none": LaunchDistribution(0.0, 0.0, 0.0),
    "small": LaunchDistribution(0.01, 0.08, 0.15),
    "nominal": LaunchDistribution(),
    "wide": LaunchDistribution(0.06, 0.5, 1.0),
}
