"""Parameter estimation from flight data: read a log, identify the airframe, validate it.

:mod:`.record` is the log as the estimator reads it (:class:`~.record.FlightRecord`) and
what it takes as known (:class:`~.record.Reference`); :mod:`.tlog_reader` reads a
telemetry log (MAVProxy, QGroundControl, this stack's) into one.
"""
