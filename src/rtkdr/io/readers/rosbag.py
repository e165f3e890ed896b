"""ROS 1 / ROS 2 bags (optional: needs the ``rosbags`` package).

Topics are picked by message type: ``sensor_msgs/NavSatFix`` -> GnssFix,
``sensor_msgs/Imu`` -> Imu (REP-103 body frame is already x forward, y left,
z up), ``geometry_msgs/TwistStamped`` and ``nav_msgs/Odometry`` -> WheelSpeed
(linear.x) + YawRate (angular.z). Times are the message header stamps, taken
as UTC unix seconds (ROS time is unix time). NavSatFix status -1 is no fix
(counted); 0 -> single, 1/2 (SBAS/GBAS augmented) -> DGNSS; the ENU position
covariance (when its type is not "unknown") gives std_east/std_north.
"""

from __future__ import annotations

import math
from collections.abc import Iterator
from pathlib import Path

from rtkdr.core.types import Fix, GnssFix, Imu, WheelSpeed, YawRate
from rtkdr.io.errors import DriveFormatError, ReadReport
from rtkdr.io.readers.context import ReaderContext

NAVSAT_TYPES = ("sensor_msgs/msg/NavSatFix", "sensor_msgs/NavSatFix")
IMU_TYPES = ("sensor_msgs/msg/Imu", "sensor_msgs/Imu")
TWIST_TYPES = ("geometry_msgs/msg/TwistStamped", "geometry_msgs/TwistStamped")
ODOM_TYPES = ("nav_msgs/msg/Odometry", "nav_msgs/Odometry")
USED_TYPES = NAVSAT_TYPES + IMU_TYPES + TWIST_TYPES + ODOM_TYPES
NAVSAT_NO_FIX = -1
NAVSAT_FIX = 0
COVARIANCE_TYPE_UNKNOWN = 0
COV_EAST, COV_NORTH = 0, 4  # diagonal of the row-major 3x3 ENU covariance
NS_TO_S = 1e-9


def _stamp(msg: object) -> float:
    st = msg.header.stamp  # type: ignore[attr-defined]
    return float(st.sec) + float(getattr(st, "nanosec", getattr(st, "nsec", 0))) * NS_TO_S


def read_rosbag(path: Path, *, name: str, report: ReadReport,
                context: ReaderContext) -> Iterator[GnssFix | Imu | WheelSpeed | YawRate]:
    """Yield records from a ROS 1 .bag, a ROS 2 bag folder / .db3 / .mcap."""
    try:
        from rosbags.highlevel import AnyReader
    except ImportError as exc:
        raise DriveFormatError(name, "reading ROS bags needs the optional 'rosbags' package: pip install rosbags") from exc
    bag = Path(path)
    if bag.is_file() and bag.suffix.lower() in (".db3", ".mcap"):
        bag = bag.parent  # ROS 2: the bag is the folder with metadata.yaml
    try:
        reader = AnyReader([bag])
        reader.open()
    except Exception as exc:  # rosbags raises its own many error types for unreadable bags
        raise DriveFormatError(name, f"cannot open bag: {str(exc)[:160]}") from exc
    try:
        conns = [c for c in reader.connections if c.msgtype in USED_TYPES]
        for c in reader.connections:
            if c.msgtype not in USED_TYPES:
                report.note(f"{name}: topic {c.topic} ({c.msgtype}) not used")
        for conn, _t_ns, raw in reader.messages(connections=conns):
            where = f"topic {conn.topic}"
            try:
                msg = reader.deserialize(raw, conn.msgtype)
            except Exception as exc:  # a corrupt message: count it, keep the rest of the bag
                report.reject(f"{conn.msgtype}: message does not deserialize", f"{where}: {str(exc)[:60]}")
                continue
            t = _stamp(msg)
            if conn.msgtype in NAVSAT_TYPES:
                rec = _navsat(msg, t, where, report)
                if rec is not None:
                    report.accept("gnss")
                    yield rec
            elif conn.msgtype in IMU_TYPES:
                a, w = msg.linear_acceleration, msg.angular_velocity
                report.accept("imu")
                yield Imu(t, a.x, a.y, a.z, w.x, w.y, w.z)
            else:
                tw = msg.twist if conn.msgtype in TWIST_TYPES else msg.twist.twist
                report.accept("wheels")
                report.accept("yaw_rate")
                yield WheelSpeed(t, float(tw.linear.x), float(tw.linear.x) < 0)
                yield YawRate(t, float(tw.angular.z))
    finally:
        reader.close()


def _navsat(msg: object, t: float, where: str, report: ReadReport) -> GnssFix | None:
    status = int(msg.status.status)  # type: ignore[attr-defined]
    if status <= NAVSAT_NO_FIX:
        report.reject("no fix", where)
        return None
    lat, lon, h = float(msg.latitude), float(msg.longitude), float(msg.altitude)  # type: ignore[attr-defined]
    if not (abs(lat) <= 90 and abs(lon) <= 180):
        report.reject("position out of range", where)
        return None
    std_e = std_n = math.nan
    if int(msg.position_covariance_type) != COVARIANCE_TYPE_UNKNOWN:  # type: ignore[attr-defined]
        cov = msg.position_covariance  # type: ignore[attr-defined]
        std_e, std_n = math.sqrt(max(cov[COV_EAST], 0.0)), math.sqrt(max(cov[COV_NORTH], 0.0))
    return GnssFix(t_s=t, lat_deg=lat, lon_deg=lon, height_m=h,
                   fix=int(Fix.SINGLE if status == NAVSAT_FIX else Fix.DGNSS),
                   h_std_m=math.hypot(std_n, std_e), std_north_m=std_n, std_east_m=std_e)
