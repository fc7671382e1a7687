"""The blocking entry point of the controller simulator (``tracker controller-sim``): serve a
:class:`~tracker.live.sim.ControllerSim` until SIGINT or SIGTERM, one line per event."""

import errno
import signal
import sys
import threading

from tracker.live.protocol import DEFAULT_PORT, format_address, parse_address
from tracker.live.sim import MAX_CONNECTIONS, ControllerSim, parse_fault


def run_controller_sim(listen=f"127.0.0.1:{DEFAULT_PORT}", capacity=5000, watchdog_ms=500, faults=(), lag_s=0.02,
                       *, log=None, stop_event=None, on_stop=None, max_connections=MAX_CONNECTIONS,
                       allow_remote=False, token=None, **core_options):
    """Return the exit status of serving a :class:`ControllerSim` until SIGINT or SIGTERM (0) or a bind failure (1).

    ``listen`` is ``HOST:PORT``; ``faults`` are :class:`Fault` or their spellings (ConfigError for a
    bad one, and for a non-loopback ``listen`` without ``allow_remote`` and a ``token``). Every event
    is one line to ``log`` (default: stderr). Signal handlers are installed only when called from the
    main thread; ``stop_event`` also ends the serving. ``on_stop(report)`` receives, after serving, a
    JSON-able dict: the controller's name, address, capacity, watchdog, lag, faults, connection cap,
    ``allow_remote``, ``token`` (``set`` or ``none``, never the token) and its last status (state,
    time, level, actual lengths, fault).
    """
    log = log or (lambda text: print(text, file=sys.stderr, flush=True))
    host, port = parse_address(listen)
    faults = [parse_fault(f) if isinstance(f, str) else f for f in faults]
    try:
        sim = ControllerSim(host, port, capacity=capacity, watchdog_ms=watchdog_ms, faults=faults, lag_s=lag_s,
                            on_event=log, max_connections=max_connections, allow_remote=allow_remote, token=token,
                            **core_options)
    except OSError as exc:
        reason = "address already in use" if exc.errno == errno.EADDRINUSE else (exc.strerror or str(exc))
        log(f"controller-sim: cannot listen on {listen}: {reason}")
        return 1
    stop = stop_event or threading.Event()
    previous = {}
    if threading.current_thread() is threading.main_thread():
        for signum in (signal.SIGINT, signal.SIGTERM):
            previous[signum] = signal.signal(signum, lambda signum, frame: stop.set())
    try:
        log(f"controller-sim {sim.core.name} listening on {format_address(*sim.address)} "
            f"(capacity {capacity}, watchdog {watchdog_ms} ms, lag {lag_s:g} s"
            + "".join(f", fault {f.kind}={f.count}" for f in faults)
            + f", up to {max_connections} connections" + (", token required" if token is not None else "") + ")")
        sim.serve_forever(stop)
        status = sim.status()
        log(f"controller-sim: stopped ({status.state}, fault {status.fault or 0})")
        if on_stop is not None:
            on_stop({"name": sim.core.name, "listen": format_address(*sim.address), "capacity": capacity,
                     "watchdog_ms": watchdog_ms, "lag_s": lag_s, "faults": [f"{f.kind}={f.count}" for f in faults],
                     "max_connections": max_connections, "allow_remote": allow_remote,
                     "token": "none" if token is None else "set",
                     "last_status": {"state": status.state, "time_ns": status.time_ns, "level": status.level,
                                     "length_mm": [float(v) for v in status.length_mm],
                                     "fault": status.fault or "0"}})
        return 0
    finally:
        sim.close()
        for signum, handler in previous.items():
            signal.signal(signum, handler)
