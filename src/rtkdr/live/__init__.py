"""Live on the car: real-time inputs (serial/TCP/file GNSS, python-can or file CAN) -> Engine -> CAN + NMEA outputs.

All I/O of ``rtkdr live`` lives here; the estimator (:mod:`rtkdr.core`) stays
I/O-free and single-threaded. Layout:

``clock``        real and controlled clocks (silence timeouts, file pacing)
``stream_nmea``  incremental NMEA / UBX parsing of a byte stream (the readers' epoch logic)
``sources``      GNSS sources (serial, TCP, file) and CAN sources (python-can bus, candump file), each a thread
``outputs``      CAN output (``rtkdr_output.dbc``) and the NMEA TCP server
``record``       the recorder: a drive folder that ``rtkdr run`` replays bit for bit
``status``       the typed :class:`LiveStatus`
``loop``         :class:`LiveLoop`: the queue and the estimator thread
"""

from rtkdr.live.loop import LiveConfig, LiveLoop
from rtkdr.live.status import LiveStatus, SourceState, SourceStatus

__all__ = ["LiveConfig", "LiveLoop", "LiveStatus", "SourceState", "SourceStatus"]
