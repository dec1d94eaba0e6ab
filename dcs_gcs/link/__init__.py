"""The vehicle link: connections, the mission protocol, streaming, telemetry logs and the
flow samples they carry. No science here: what is computed on the samples is
:mod:`dcs_gcs.analysis`'s.

Public API (import from the submodules; this package imports nothing itself):

:mod:`dcs_gcs.link.connection`
    ``ConnectionUrl.parse(url, baud=None)`` with ``.pymavlink()`` / ``.mavsdk()`` (one URL
    for both backends); ``parse_target("1:1") -> (1, 1)``; ``parse_signing_key(hex) -> bytes``;
    ``MavConnection(url, *, target=(1, 1), source_system=255, source_component=190,
    signing_key=None, tlog=None, heartbeat_interval=1.0, baud=None)`` with ``open()``,
    ``close()`` (or ``with``), ``wait_heartbeat(timeout=5.0)``, ``send(msg)``, ``mav`` (the
    pymavlink encoder: ``conn.mav.<msg>_encode(...)``, ``conn.mav.<msg>_send(...)``, both
    thread-safe and recorded), ``subscribe(types, *, from_target=True) -> Subscription``
    (``get(timeout)``, ``close()``), ``recv_match(types, timeout, condition=None)``,
    ``heartbeat_age()``, ``last_heartbeat``, counters ``received`` / ``sent`` / ``rejected``
    (``rejected_unsigned``, ``rejected_bad_signature``), ``signing_problem()`` (why signing
    keeps the vehicle and us apart, or None), ``round_trip`` (the link's
    :class:`~dcs_gcs.link.roundtrip.RoundTrip`), ``send_raw(packet)`` (an already packed
    packet, recorded), ``add_listener(fn)`` / ``remove_listener(fn)`` (every incoming
    message, on the reader thread); ``connect(url, *, timeout=5.0, **kwargs)`` opens and
    waits for the heartbeat; ``mavlink2_connection(url, *, source_system,
    source_component)``, a pymavlink link speaking MAVLink 2 whatever pymavlink's dialect.
    Errors: ``ConnectionUrlError``, ``ConnectionFailed``, ``NoHeartbeat`` (``SigningMismatch``
    when signing is why), ``SigningKeyError``.
:mod:`dcs_gcs.link.roundtrip`
    ``RoundTrip()`` with ``add(seconds)``, ``srtt``, ``rto``, ``timeout(default, resends=0)``.
:mod:`dcs_gcs.link.mission_client`
    ``MissionClient(conn, *, timeout=1.5, item_timeout=0.25, retries=5, attempts=1)`` with
    ``upload(items, *, mission_type=0, verify=True, home_item=False, progress=None) ->
    UploadResult`` (``items``, ``seconds``, ``retries``, ``restarts``, ``resent``,
    ``verified``, ``verify_error``, ``final_ack``, ``upload`` / ``verify``
    :class:`TransferResult`, ``to_dict()``), ``download(*,
    mission_type=0, progress=None) -> TransferResult`` (``.items``), ``clear(*,
    mission_type=0)``, ``set_current(seq)``; ``compare_missions(sent, got, home_item=False)``;
    ``MissionState`` (the states of the machine). Errors: ``MissionError`` and its subclasses
    ``AckTimeout``, ``MaxRetryExceeded``, ``MissionRejected`` (``.result``, a
    MAV_MISSION_RESULT name), ``MissionTypeMismatch``, ``RequestRangeError``,
    ``MissingRequests`` (``.missing``), ``ItemMismatch`` (``.seq``, ``.field``).
:mod:`dcs_gcs.link.tlog`
    ``TlogWriter(path, *, flush_interval=0.5, append=False)`` (``write(packet,
    timestamp=None)``, ``close()``); ``read_tlog(path)`` yields ``(unix_time, message)``
    and stops cleanly at a cut-off record; ``packet_length(buf, offset)``.
:mod:`dcs_gcs.link.samples`
    ``SampleExtractor(geo, *, t0=0.0, time_origin=0.0, source=(1, 1), position="auto",
    max_age=1.0)`` fed with ``add(msg)``, read with ``samples()`` / ``track()``
    (:class:`dcs_gcs.flow.FlowSamples`, :class:`dcs_gcs.flow.Track`) and
    ``sensor_noise()`` (WIND_COV ``var_horiz``, domain units); ``samples_from_tlog(path,
    geo, *, t0=0.0, time_origin=0.0, source=(1, 1), position="auto") -> (FlowSamples,
    Track)``; ``SampleRecorder(conn, extractor)`` feeds an extractor from a live link
    (``with`` block).

:mod:`dcs_gcs.link.commands`
    ``PymavlinkControl(conn)``: ``arm()``, ``hold(quick=False)``, ``start_mission()``,
    ``return_to_launch()``, ``start_offboard()``, ``send_setpoint(Setpoint)``,
    ``set_mode("mission" | "hold" | "offboard")``, ``command(MAV_CMD, *params)``;
    ``Setpoint`` (local NED position and velocity, ``time_boot_ms``); ``is_mode(heartbeat,
    kind)``, ``is_armed(heartbeat)``. Errors: ``CommandDenied`` (``.result``),
    ``CommandTimeout``, ``ModeUnavailable``.
:mod:`dcs_gcs.link.mavsdk_backend`
    ``MavsdkLink(url | conn=MavConnection, *, target=(1, 1), timeout=5.0)``: the same
    controls as ``PymavlinkControl`` (``return_to_launch()`` too) plus ``upload(items, *,
    verify=True, home_item=False, attempts=1, progress=None) -> UploadResult``,
    ``download()``, ``clear()``, ``mission_progress()``, ``mission_finished()``,
    ``upload_fence(items, *, attempts=1) -> UploadResult`` (MissionRaw's geofence
    transfer), ``close()``. Errors: the mission client's named errors,
    ``MavsdkUnsupported`` (signing, components other than 1).
:mod:`dcs_gcs.link.offboard`
    ``OffboardStreamer(conn, plan, control=None, *, rate=20.0, prestream=1.0, arm=True,
    heartbeat_timeout=3.0, stop_event=None, progress=None, clock=None, frame=None).run()
    -> OffboardResult`` (``OffboardState`` machine); ``VehicleClock`` (the vehicle's clock
    from its ``time_boot_ms``). Errors: ``VehicleLost``, ``OffboardLost``.
:mod:`dcs_gcs.link.fly`
    ``fly(plan, url, mode="mission" | "offboard", via="pymavlink" | "mavsdk", log=None,
    arm=True, progress=None, stop_event=None, *, target, signing_key, timeout, rate,
    heartbeat_timeout, attempts, baud, fence=None, confirm=None) -> FlightResult`` (the
    mission checked against the plan's geofence, ``confirm(summary, warnings) -> bool``
    asked before anything is sent, the fence uploaded first); ``MissionInterrupted`` (the
    vehicle left its mission by itself); ``vehicle_kind(heartbeat)``; ``flight_start(log)``;
    ``sidecar_path(log)`` (``LOG.json``).
:mod:`dcs_gcs.link.flight_log`
    ``read_flight(log, plan, *, t0=None, time_origin=0.0 | "start", source=(1, 1)) ->
    FlightLog`` (``samples``, plan-aligned ``track``, the sensor's ``noise``, ``t0``,
    ``time_origin``), which :func:`dcs_gcs.analysis.review_flight` takes; unreadable or
    sample-less logs are :class:`dcs_gcs.errors.DcsError` (2).
:mod:`dcs_gcs.link.monitor`
    ``LinkMonitor(geo, ...)``: ``add(msg)``, ``set_mission(items)``, ``status() ->
    VehicleStatus`` (mode, armed, position, link quality, ground speed, heading, battery,
    GPS, geofence, latest STATUSTEXT, home (HOME_POSITION), distance and time to the current
    item).

Every other error is a :class:`dcs_gcs.errors.LinkError` (exit code 3).
"""
