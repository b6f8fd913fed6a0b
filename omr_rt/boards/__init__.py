"""What the motor boards tell beyond the control loop's frames, and the checks made on it.

``telemetry`` (the reports kept per board), ``poller`` (RTR requests spread
over time), ``limits`` (the [safety] thresholds), ``endpoints`` (ODrive's
flat endpoint list and RxSdo values), ``preflight`` (the checks before
arming, a phase of the daemon's loop and ``omr-rt check-boards``; its
verdicts in ``judge`` and ``board_settings``), ``watch`` (the daemon's use
of the telemetry), ``setup`` (``omr-rt setup-boards``) and ``wheels``
(``omr-rt check-wheels``). Below the daemon: nothing here imports it.
"""
