"""The vehicle link: connections, the mission protocol, telemetry logs and flow samples.

Public API (import from the submodules; this package imports nothing heavy itself):

- :mod:`dcs_gcs.link.connection`:
  ``ConnectionUrl.parse(url, baud=None)`` (``.pymavlink()``, ``.mavsdk()``),
  ``parse_target("1:1")``, ``parse_signing_key(hex)``,
  ``MavConnection(url, *, target=(1, 1), source_system=255, source_component=190,
  signing_key=None, tlog=None, heartbeat_interval=1.0, baud=None)`` with ``open()``,
  ``close()``, ``wait_heartbeat(timeout)``, ``send(msg)``, ``mav`` (pymavlink encoder),
  ``subscribe(types, from_target=True) -> Subscription`` (``get(timeout)``),
  ``recv_match(types, timeout, condition=None)``, ``heartbeat_age()``;
  ``connect(url, timeout=5.0, **kwargs)`` opens and waits for the heartbeat.
  Errors: ``ConnectionUrlError``, ``ConnectionFailed``, ``NoHeartbeat``, ``SigningKeyError``.
- :mod:`dcs_gcs.link.mission_client`: ``MissionClient(conn, *, timeout=1.5,
  item_timeout=0.25, retries=5)`` with ``upload(items, *, mission_type=0, verify=True,
  home_item=False, progress=None) -> UploadResult``, ``download(*, mission_type=0,
  progress=None) -> TransferResult``, ``clear(*, mission_type=0)``, ``set_current(seq)``;
  ``MissionState``; errors ``MissionError`` > ``AckTimeout``, ``MaxRetryExceeded``,
  ``MissionRejected`` (``.result``), ``MissionTypeMismatch``, ``RequestRangeError``,
  ``MissingRequests`` (``.missing``), ``ItemMismatch`` (``.seq``, ``.field``).
- :mod:`dcs_gcs.link.tlog`: ``TlogWriter(path, *, flush_interval=0.5)`` (``write(packet)``,
  ``close()``), ``read_tlog(path) -> iterator of (unix_time, message)``.
- :mod:`dcs_gcs.link.samples`: ``FlowSamples`` / ``Track`` (numpy arrays in flow time and
  domain units), ``SampleExtractor(geo, *, t0, time_scale, time_origin)`` fed message by
  message, ``samples_from_tlog(path, geo, t0=0.0, time_origin=0.0)``, ``SampleRecorder``
  (live, from a ``MavConnection``).

Every error is a :class:`dcs_gcs.errors.LinkError` (exit code 3).
"""
