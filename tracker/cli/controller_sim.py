"""``tracker controller-sim``: a simulated hexapod controller speaking the tracker setpoint protocol v1.

It serves until SIGINT or SIGTERM (exit 0); every event is one line on stderr. See
:mod:`tracker.live.sim` for the simulator and its bounds, :mod:`tracker.live.faults` for the ``--fault``
spellings. Listening beyond loopback needs ``--allow-remote`` and a token (``--token-file`` or
``TRACKER_CONTROLLER_TOKEN``): otherwise one line and exit 2.
"""

from tracker.cli.common import floats


def add_parser(verbs):
    sim = verbs.add_parser(
        "controller-sim", help="a simulated controller for tracker track (the setpoint protocol v1, over TCP)",
        description="Serve the tracker setpoint protocol v1 with six simulated actuators (a first-order lag, "
        "speed and acceleration limits, a stroke) until Ctrl-C. Faults can be injected with --fault.")
    sim.add_argument("--listen", metavar="HOST:PORT", default="127.0.0.1:5151",
                     help="address to listen on (default 127.0.0.1:5151; port 0: any free port)")
    sim.add_argument("--capacity", metavar="N", type=int, default=5000,
                     help="buffer capacity, setpoints (default 5000)")
    sim.add_argument("--watchdog-ms", metavar="M", type=int, default=500,
                     help="stop when no line arrives for M ms while ARMED or RUNNING (default 500)")
    sim.add_argument("--fault", metavar="KIND=N[:X]", action="append", default=[],
                     help="inject a fault (repeatable): drop-after=N[:MS], refuse-batch=K[:CODE], stall-after=N, "
                     "vanish-after=N, limit-after=N")
    sim.add_argument("--lag-s", metavar="S", type=float, default=0.02,
                     help="time constant of the actuators' first-order lag (default 0.02)")
    sim.add_argument("--speed-max-mm-s", metavar="V", type=float, default=100.0,
                     help="actuator speed limit (default 100; a run at --speed K needs K times the real one)")
    sim.add_argument("--acceleration-max-mm-s2", metavar="A", type=float, default=500.0,
                     help="actuator acceleration limit (default 500; a run at --speed K needs K**2 times the real one)")
    sim.add_argument("--stroke-mm", metavar="MIN,MAX", help="the actuators' stroke (default 550,1400)")
    sim.add_argument("--initial-length-mm", metavar="L[,L2,...,L6]",
                     help="where the legs start: one length for all or six (default: mid-stroke)")
    sim.add_argument("--name", default="tracker-sim", help="the controller's name in its HELLO reply")
    sim.add_argument("--max-connections", metavar="N", type=int, default=16,
                     help="connections served at once (default 16); one more is refused with ERR STATE")
    sim.add_argument("--allow-remote", action="store_true",
                     help="allow --listen on an address that is not loopback (a token is then required)")
    sim.add_argument("--token-file", metavar="FILE",
                     help="a shared token (16 to 128 of A-Z a-z 0-9 . _ ~ + / = -) that clients must present "
                     "(HELLO ... token=, or AUTH); default: the environment variable TRACKER_CONTROLLER_TOKEN, if set")
    sim.add_argument("--json", action="store_true",
                     help="when it stops, print one JSON document on stdout: its settings and last status")
    sim.set_defaults(run=run)


def run(args, out):
    from tracker.exceptions import ConfigError
    from tracker.live.protocol import load_token
    from tracker.live.sim import run_controller_sim

    options = {"speed_max_mm_s": args.speed_max_mm_s, "acceleration_max_mm_s2": args.acceleration_max_mm_s2,
               "name": args.name, "max_connections": args.max_connections, "allow_remote": args.allow_remote,
               "token": load_token(args.token_file)}
    if args.stroke_mm is not None:
        options["stroke_mm"] = floats(args.stroke_mm, 2, "--stroke-mm")
    if args.initial_length_mm is not None:
        values = args.initial_length_mm.split(",")
        if len(values) not in (1, 6):
            raise ConfigError(f"--initial-length-mm: expected one length or six, got {args.initial_length_mm!r}")
        options["initial_length_mm"] = floats(args.initial_length_mm, len(values), "--initial-length-mm")
    if args.json:
        from tracker.cli.render import dumps

        options["on_stop"] = lambda report: print(dumps(report), file=out, flush=True)
    return run_controller_sim(args.listen, args.capacity, args.watchdog_ms, args.fault, args.lag_s, **options)
