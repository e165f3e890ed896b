"""rtkdr: lane-level vehicle position from low-cost RTK GNSS + CAN wheel/yaw-rate + a small IMU.

Conventions (stated once, used everywhere)
------------------------------------------
Units
    SI and radians inside the package. Degrees, km/h and g appear only at the
    edges (file columns, CLI, config files) and carry the unit in their name
    (``heading_deg``, ``yaw_rate_dps``, ``step_dps``). Config values are
    converted to SI once, at load.

Clock
    One clock, ``t_s``: float seconds. Drive folders and raw logs are put on
    the UTC clock (unix seconds). float64 keeps ~0.5 us resolution at unix
    epoch magnitudes, enough for 100 Hz sensors.

Plane ("grid") frame
    Positions are handled in a projected plane (transverse Mercator centred
    on the drive by default, UTM or any pyproj CRS on request):
    ``east_m`` (x), ``north_m`` (y), right-handed with z up (ENU-like).

Heading
    Inside the estimator the heading is the *grid yaw* ``yaw_rad``: the angle
    of the vehicle's x axis from grid east, counter-clockwise positive, so that
    a positive (left-turning) yaw rate increases it and dead reckoning reads
    ``east += d cos(yaw)``, ``north += d sin(yaw)``. At the edges it becomes
    the compass ``heading_deg``: clockwise from true north, in [0, 360)
    (see :func:`rtkdr.core.angles.compass_deg_from_yaw`; the grid's meridian
    convergence is applied by the I/O layer that knows the projection).

Vehicle frame (ISO 8855)
    x forward, y left, z up. Yaw rate about z positive turning LEFT. Pitch
    angle and road slope positive nose-up / uphill; ``gyro_y`` follows the
    right-hand rule about y (left), so pitch rate = ``-gyro_y``.
    Accelerometers give specific force: at rest on an uphill slope theta,
    ``acc_x = g sin(theta)``, ``acc_z = g cos(theta)``.

Layout (arrows point one way: core <- io <- eval/replay <- cli)
    ``rtkdr.core``    numpy-only streaming estimator (paper sections 3.1-3.5)
    ``rtkdr.io``      drive-folder and raw-log readers, projection, track writer
    ``rtkdr.replay``  the thin loop that feeds a drive to the engine
    ``rtkdr.eval``    lateral/longitudinal error metrics against a reference
    ``rtkdr.sim``     drive simulator with ground truth
    ``rtkdr.cli``     the ``rtkdr`` command (typer)
"""

__version__ = "0.1.0"
