"""The factor-graph estimator on GTSAM (``rtkdr run --smooth``; beyond the paper, docs/algorithm.md "Factor graph").

Conventions (as the rest of rtkdr, see the ``rtkdr`` package docstring):

- the plane: ``east_m``, ``north_m`` of the drive's transverse Mercator; ``yaw_rad`` grid yaw,
  counter-clockwise from grid east;
- a node is the vehicle reference point (rear-axle centre) as a ``gtsam.Pose2`` (x = east_m, y = north_m,
  theta = yaw_rad) at one speed step's time; GTSAM perturbs a Pose2 in its body frame, so a factor's pose
  Jacobian is the world-frame one times :func:`rtkdr.graph.factors.pose2_tangent` (written out in each factor);
- the odometry bias ``B`` is a Vector2 (yaw-rate offset [rad/s], wheel scale [1]) held for
  ``graph.bias_spacing_s``; the GNSS error bias ``G`` a Vector2 (east_m, north_m) per ``graph.gnss_bias_spacing_s``;
  the GNSS latency ``L`` one Vector1 [s] for the drive;
- every sensor is one factor module in :mod:`rtkdr.graph.factors` with a pure function
  ``*_residual(...) -> (residual, jacobians)`` (tested against finite differences) and a GTSAM wrapper.

Needs the ``gtsam`` package (the ``[graph]`` extra); the causal estimator (``rtkdr.core``) does not.
"""
