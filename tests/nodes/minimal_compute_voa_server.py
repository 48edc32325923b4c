"""Test node: a minimal ~/compute_voa server for one perfect-information sensor configuration.

Grasp scores come from the ``grasp_scores`` parameter (row-major |P| x |G|, with
``num_grasps``). With a perfect sensor the posterior is a point mass on the true pose, so
VOA = sum_p b_p max_g Gamma[p, g] - sum_p b_p Gamma[p, g_max(b)].
"""

from __future__ import annotations

import numpy as np
import rclpy
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node

from voa_core import names
from voa_interfaces.srv import ComputeVoa


class MinimalComputeVoaServer(Node):
    def __init__(self) -> None:
        super().__init__(names.HELPER_NODE)
        scores = self.declare_parameter("grasp_scores", [0.0]).value
        num_grasps = self.declare_parameter("num_grasps", 1).value
        self.object_id = self.declare_parameter("object_id", "test_object").value
        self.gamma = np.asarray(scores, dtype=float).reshape(-1, int(num_grasps))
        self.create_service(ComputeVoa, names.COMPUTE_VOA_SERVICE, self._on_compute_voa)

    def _on_compute_voa(self, req: ComputeVoa.Request, res: ComputeVoa.Response):
        n_poses = self.gamma.shape[0]
        weights = np.asarray(req.weights, dtype=float)
        if weights.size == 0:
            weights = np.full(n_poses, 1.0 / n_poses)
        if req.object_id != self.object_id or weights.shape != (n_poses,):
            res.success = False
            res.message = f"expected object {self.object_id!r} and {n_poses} weights"
            res.best_index = -1
            return res
        weights = weights / weights.sum()
        g0 = int(np.argmax(weights @ self.gamma))
        without = float(weights @ self.gamma[:, g0])
        voa = float(weights @ self.gamma.max(axis=1)) - without
        res.success = True
        res.voa = [voa]
        res.best_index = 0 if voa > req.sensing_cost else -1
        res.best_voa = voa
        res.expected_score_without_help = without
        return res


def main() -> None:
    rclpy.init()
    node = MinimalComputeVoaServer()
    try:
        rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        node.destroy_node()
        rclpy.try_shutdown()


if __name__ == "__main__":
    main()
