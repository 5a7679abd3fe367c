"""The launch: how the operator's hand scatters the walker's first state.

In the experiment the walker is placed and pushed by hand, so its first state scatters
around the gait it should join. ``LaunchDistribution`` models that scatter as
independent Gaussian errors on the post-impact state's angle and rates around the
limit cycle. Kept apart from the Monte Carlo (numpy only), so that a protocol's
``launch:`` is checked without loading the compiled model.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    import numpy as np

    from sim_model.hybrid import GaitState


@dataclass(frozen=True)
class LaunchDistribution:
    """Standard deviations of the launch error around the limit-cycle state."""

    sigma_theta_1_rad: float = 0.03
    sigma_dtheta_1_rad_s: float = 0.25
    sigma_dtheta_2_rad_s: float = 0.5

    def sample(self, centre: GaitState, rng: np.random.Generator) -> GaitState:
        from sim_model.hybrid import GaitState

        e = rng.standard_normal(3)
        return GaitState(
            theta_1_rad=centre.theta_1_rad + self.sigma_theta_1_rad * e[0],
            l_1_m=centre.l_1_m,
            l_2_m=centre.l_2_m,
            dtheta_1_rad_s=centre.dtheta_1_rad_s + self.sigma_dtheta_1_rad_s * e[1],
            dtheta_2_rad_s=centre.dtheta_2_rad_s + self.sigma_dtheta_2_rad_s * e[2],
            tau0_s=centre.tau0_s,
        )


#: Named spreads, as protocols write them (``launch: {spread: nominal}``).
SPREADS: dict[str, LaunchDistribution] = {
    "none": LaunchDistribution(0.0, 0.0, 0.0),
    "small": LaunchDistribution(0.01, 0.08, 0.15),
    "nominal": LaunchDistribution(),
    "wide": LaunchDistribution(0.06, 0.5, 1.0),
}
