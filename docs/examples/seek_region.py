"""seek_region: a small controller for cybership-harness. Each vessel is pulled towards the region's centre by a PD
law, with the target's own motion fed forward, and pushed away from the neighbours inside its danger radius."""

import numpy as np

from controllers.base import Parameter, declare


class SeekRegion:
    def __init__(self, context, kp, kd, repulsion):
        self.M = context.nominal.mass_matrix  # what the controller may know of the vessel (eq. (2))
        self.L, self.r = context.collision_distance, context.danger_radius
        self.kp, self.kd, self.repulsion = kp, kd, repulsion

    def reset(self, n_vessels, control_period):
        pass  # no state of its own

    def act(self, obs):
        psi = obs.eta[:, 2]
        c, s = np.cos(psi), np.sin(psi)
        q_dot = np.stack([c * obs.nu[:, 0] - s * obs.nu[:, 1], s * obs.nu[:, 0] + c * obs.nu[:, 1]], axis=1)
        target = obs.target
        a = target.ddq0 - self.kp * (obs.eta[:, :2] - target.q0) + self.kd * (target.dq0 - q_dot)
        # A neighbour's state comes from the edge rows only: what vessel edge_i knows of vessel edge_j.
        away = obs.eta[obs.edge_i, :2] - obs.edge_eta[:, :2]
        d = np.linalg.norm(away, axis=1)
        near = obs.edge_in_h & (d < self.r)
        push = np.where(near, self.repulsion / np.maximum(d - self.L, 0.05) ** 2, 0.0)
        np.add.at(a, obs.edge_i, (push / np.maximum(d, 1e-9))[:, None] * away)
        heading = (target.psi_d - psi + np.pi) % (2 * np.pi) - np.pi
        a_psi = target.ddpsi_d + self.kp * heading + self.kd * (target.dpsi_d - obs.nu[:, 2])
        body = np.stack([c * a[:, 0] + s * a[:, 1], -s * a[:, 0] + c * a[:, 1], a_psi], axis=1)  # R(psi)^T a
        return body @ self.M.T  # tau = M a, row i for vessel i: [X (N), Y (N), N (N m)]


@declare(Parameter("kp", float, 0.5, unit="1/s^2", doc="position and heading gain", positive=True),
         Parameter("kd", float, 1.5, unit="1/s", doc="velocity gain", positive=True),
         Parameter("repulsion", float, 0.2, unit="m^3/s^2", doc="push between vessels within r", nonnegative=True),
         needs_target=True)
def make(context, *, kp, kd, repulsion):
    """The factory: cybership-harness calls make(context, **[controller.params])."""
    return SeekRegion(context, kp, kd, repulsion)
