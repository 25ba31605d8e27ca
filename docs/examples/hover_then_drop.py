"""A minimal landing controller: descend at 0.5 m/s, then at 0.2 m/s below half a metre."""


class HoverThenDrop:
    name = "hover-then-drop"  # the id in tables, reports and threshold files

    def reset(self, spec):  # spec: dockbench.controller.EpisodeSpec (nominal values only)
        self.u_hover = spec.plant.hover_thrust(0.0)  # thrust per nominal mass that holds height
        self.u_min, self.u_max = spec.u_min_mps2, spec.u_max_mps2

    def act(self, obs):  # obs: dockbench.controller.Observation (noisy, possibly delayed)
        v_target = -0.5 if obs.height_m > 0.5 else -0.2  # m/s, negative = down
        u = self.u_hover - 3.0 * (obs.velocity_mps - v_target)  # P control of the own velocity
        return min(max(u, self.u_min), self.u_max)  # m/s^2; the harness clips it too
