"""The streaming RTK-DR estimator: numpy-only, no I/O, one sample at a time.

Paper sections (docs/algorithm.md) and where they live:

- 3.1 slope and 2D displacement   :mod:`rtkdr.core.slope`
- 3.2 real-time and interval DR   :mod:`rtkdr.core.dr`
- 3.3 GPS heading and validation  :mod:`rtkdr.core.validation`
- 3.4 drift / mount / scale       :mod:`rtkdr.core.calibration`
- 3.5 fusion and error estimate   :mod:`rtkdr.core.fusion` (pure functions), :mod:`rtkdr.core.paper_blend`, :mod:`rtkdr.core.ekf_fusion`
- the RTS smoother (offline)      :mod:`rtkdr.core.smoother`
- the push-style engine           :mod:`rtkdr.core.engine` over its parts: :mod:`~rtkdr.core.inputs`, :mod:`~rtkdr.core.odometry`, :mod:`~rtkdr.core.epochs`, :mod:`~rtkdr.core.calibrator`, :mod:`~rtkdr.core.fusion_api`
"""

from rtkdr.core.config import Params
from rtkdr.core.engine import Calibration, Engine
from rtkdr.core.types import (
    Fix,
    GnssPosition,
    Imu,
    Mode,
    Status,
    StepOutput,
    WheelSpeed,
    WheelSpeeds,
    WheelTicks,
    YawRate,
)

__all__ = [
    "Calibration",
    "Engine",
    "Fix",
    "GnssPosition",
    "Imu",
    "Mode",
    "Params",
    "Status",
    "StepOutput",
    "WheelSpeed",
    "WheelSpeeds",
    "WheelTicks",
    "YawRate",
]
