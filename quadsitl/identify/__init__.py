"""Parameter estimation from flight data: read a log, identify the airframe, validate it.

:mod:`.record` is the log as the estimator reads it (:class:`~.record.FlightRecord`) and
what it takes as known (:class:`~.record.Reference`); :mod:`.tlog_reader` reads a
telemetry log (MAVProxy, QGroundControl, this stack's) into one. :mod:`.estimate`
identifies the airframe from a record (:func:`~.estimate.identify`; the method is its
docstring) through :mod:`.prepare` (checks, the airborne part, IMU biases), :mod:`.fit`
(the equation-error fit), :mod:`.assemble` (the scale, standard errors, the excitation
check), :mod:`.validate` (the held-out simulation); :mod:`.identification` is the
result and the airframe and vehicle files it makes.
"""
