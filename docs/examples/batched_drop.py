"""HoverThenDrop with the optional batched interface: the same law, one row per episode."""

import numpy as np

from hover_then_drop import HoverThenDrop


class BatchedDrop(HoverThenDrop):
    name = "hover-then-drop"  # the same controller, so two runs of it can be compared

    def reset_batch(self, specs):  # one EpisodeSpec per episode of the batch
        self.u_hover_rows = np.array([s.plant.hover_thrust(0.0) for s in specs])
        self.u_min_rows = np.array([s.u_min_mps2 for s in specs])
        self.u_max_rows = np.array([s.u_max_mps2 for s in specs])

    def act_batch(self, obs):  # obs: dockbench.batch.BatchObservation, rows = running episodes
        i = obs.index  # each row's episode: its position in the list given to reset_batch
        v_target = np.where(obs.height_m > 0.5, -0.5, -0.2)
        u = self.u_hover_rows[i] - 3.0 * (obs.velocity_mps - v_target)  # elementwise, as act()
        return np.minimum(np.maximum(u, self.u_min_rows[i]), self.u_max_rows[i])
