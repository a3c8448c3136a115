"""shape_node: measured ``pressure`` → model-predicted ``shape``, ``tip_pose``, ``shape_markers``.

At ``rate`` Hz the node runs the profile's shape predictor
(:mod:`softarm_ros.models.predictors`) on the latest measured pressures and publishes the
backbone as a ``nav_msgs/Path`` (base first), the tip as ``geometry_msgs/PoseStamped`` and an
RViz ``MarkerArray`` (backbone line strip, tip sphere, surface triangle list where the model
has a surface). No reading yet, or a model failure, publishes nothing and is reported on
``/diagnostics``.
"""

from __future__ import annotations

import numpy as np
from geometry_msgs.msg import Point, Pose, PoseStamped, Quaternion
from nav_msgs.msg import Path
from std_msgs.msg import ColorRGBA, Float64MultiArray
from visualization_msgs.msg import Marker, MarkerArray

from softarm_ros.models.predictors import planar_quaternion, predictor_for
from softarm_ros.nodes._common import (BASE_FRAME, COMMAND_QOS, ERROR, OK, SENSOR_QOS, WARN,
                                       Param, SoftarmNode, float_list, run_node)

DIAGNOSTIC_PERIOD = 1.0  # s
BACKBONE_WIDTH = 0.004  # m, line width of the backbone marker
TIP_DIAMETER = 0.008  # m


class ShapeNode(SoftarmNode):
    """Publishes the model-predicted shape of the robot."""

    def __init__(self, **kwargs) -> None:
        super().__init__('shape_node', **kwargs)
        self.params = self.declare([
            Param('rate', 30.0, 'publication rate [Hz]', 0.1, 500.0, read_only=True),
            Param('model', '', 'profile section to predict (empty: the first known one)',
                  read_only=True),
            Param('frame_id', BASE_FRAME, 'frame of the published shape', read_only=True),
            Param('tip_force', self._default_load(), 'modelled dead load (Fx, Fy) in the '
                  'base frame [N] (planar arm)', check=float_list('tip_force', 2), read_only=True),
        ])
        self.model, self.n_chambers, self.predict = predictor_for(
            self.profile, self.params['model'], self.params['tip_force'])
        self.latest: np.ndarray | None = None
        self.published = 0
        self.path_pub = self.create_publisher(Path, 'shape', COMMAND_QOS)
        self.tip_pub = self.create_publisher(PoseStamped, 'tip_pose', COMMAND_QOS)
        self.marker_pub = self.create_publisher(MarkerArray, 'shape_markers', COMMAND_QOS)
        self.create_subscription(Float64MultiArray, 'pressure', self.on_pressure, SENSOR_QOS)
        self.create_timer(1.0 / self.params['rate'], self.on_timer)
        self.create_timer(DIAGNOSTIC_PERIOD, self.on_diagnostic_timer)
        self.diagnostics.update(OK, 'waiting for pressure readings', model=self.model)

    def _default_load(self) -> list[float]:
        if 'arm' not in self.profile:
            return [0.0, 0.0]
        from softarm_ros.sim.bench import arm_operating_point

        return list(arm_operating_point(self.profile)[0])

    def on_pressure(self, msg: Float64MultiArray) -> None:
        """Keep the latest finite reading of the right length."""
        values = np.asarray(msg.data, dtype=float)
        if values.shape != (self.n_chambers,) or not np.all(np.isfinite(values)):
            self.diagnostics.count('bad_readings')
            return
        self.latest = values

    def on_timer(self) -> None:
        """Predict and publish the shape from the latest reading."""
        if self.latest is None:
            return
        try:
            shape = self.predict(self.latest)
        except (ValueError, ArithmeticError) as exc:
            self.diagnostics.count('model_failures')
            self.diagnostics.report(ERROR, f'model failed: {exc}')
            return
        stamp = self.get_clock().now().to_msg()
        frame = self.params['frame_id']
        path = Path()
        path.header.stamp, path.header.frame_id = stamp, frame
        quaternions = _tangent_quaternions(shape.points)
        path.poses = [self._pose_stamped(path.header, None, point, q)
                      for point, q in zip(shape.points, quaternions, strict=True)]
        tip = self._pose_stamped(stamp, frame, shape.tip_position, shape.tip_quaternion)
        self.path_pub.publish(path)
        self.tip_pub.publish(tip)
        self.marker_pub.publish(self._markers(stamp, frame, shape))
        self.published += 1

    @staticmethod
    def _pose_stamped(stamp, frame, position, quaternion) -> PoseStamped:
        """A PoseStamped; ``frame`` None means ``stamp`` is a whole Header to share."""
        msg = PoseStamped()
        if frame is None:
            msg.header = stamp
        else:
            msg.header.stamp, msg.header.frame_id = stamp, frame
        msg.pose = Pose()
        msg.pose.position = Point(x=float(position[0]), y=float(position[1]),
                                  z=float(position[2]))
        msg.pose.orientation = Quaternion(x=float(quaternion[0]), y=float(quaternion[1]),
                                          z=float(quaternion[2]), w=float(quaternion[3]))
        return msg

    def _markers(self, stamp, frame, shape) -> MarkerArray:
        backbone = Marker(ns='softarm', id=0, type=Marker.LINE_STRIP, action=Marker.ADD)
        backbone.header.stamp, backbone.header.frame_id = stamp, frame
        backbone.pose.orientation.w = 1.0
        backbone.scale.x = BACKBONE_WIDTH
        backbone.color = ColorRGBA(r=0.9, g=0.4, b=0.1, a=1.0)
        backbone.points = [Point(x=float(x), y=float(y), z=float(z)) for x, y, z in shape.points]
        tip = Marker(ns='softarm', id=1, type=Marker.SPHERE, action=Marker.ADD)
        tip.header.stamp, tip.header.frame_id = stamp, frame
        tip.pose.position = Point(x=float(shape.tip_position[0]),
                                  y=float(shape.tip_position[1]),
                                  z=float(shape.tip_position[2]))
        tip.pose.orientation.w = 1.0
        tip.scale.x = tip.scale.y = tip.scale.z = TIP_DIAMETER
        tip.color = ColorRGBA(r=0.1, g=0.6, b=0.9, a=1.0)
        markers = [backbone, tip]
        if len(shape.triangles):
            surface = Marker(ns='softarm', id=2, type=Marker.TRIANGLE_LIST, action=Marker.ADD)
            surface.header.stamp, surface.header.frame_id = stamp, frame
            surface.pose.orientation.w = 1.0
            surface.scale.x = surface.scale.y = surface.scale.z = 1.0
            surface.color = ColorRGBA(r=0.5, g=0.7, b=0.5, a=0.8)
            surface.points = [Point(x=float(x), y=float(y), z=float(z))
                              for triangle in shape.triangles for x, y, z in triangle]
            markers.append(surface)
        return MarkerArray(markers=markers)

    def on_diagnostic_timer(self) -> None:
        """Report how many shapes went out."""
        if self.latest is None:
            self.diagnostics.update(WARN, 'no pressure readings yet')
        else:
            self.diagnostics.update(OK, 'publishing', shapes_published=self.published)
        self.diagnostics.publish()


def _tangent_quaternions(points: np.ndarray) -> list[tuple]:
    """Orientation of each backbone point: x axis along the local tangent (planar heading).

    For a backbone leaving the x–y plane the yaw of the tangent's projection is used; 3-D
    robots publish their own tip orientation separately.
    """
    pts = np.asarray(points, dtype=float)
    if len(pts) < 2:
        return [(0.0, 0.0, 0.0, 1.0)] * len(pts)
    d = np.gradient(pts, axis=0)
    headings = np.arctan2(d[:, 1], d[:, 0])
    return [planar_quaternion(float(h)) for h in headings]


NODE = ShapeNode  # what `softarm bringup` instantiates


def main(args=None) -> int:
    """Entry point of ``shape_node``."""
    return run_node(ShapeNode, args)


if __name__ == '__main__':
    raise SystemExit(main())
