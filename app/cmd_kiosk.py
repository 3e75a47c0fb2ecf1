"""``animesh kiosk --config kiosk.toml``: the unattended installation (docs/kiosk.md).

Also: ``--print-service`` (the systemd unit that keeps it running), ``--print-config`` (a
config with every key at its default), ``--check`` (read the config and stop), and for trying
it out: ``--simulate SEED`` (simulated visitors instead of the devices), ``--fast`` (with
``--simulate``: as fast as the CPU goes, headless), ``--seconds S``, ``--screenshots DIR`` (one
PNG of each screen), ``--windowed``, ``--test-stall S`` (the frame loop hangs after S seconds:
the watchdog must restart it).
"""
from __future__ import annotations

import json
import sys

from animesh.app import argtypes
from animesh.app.kiosk.check import check_config
from animesh.app.kiosk.config import example_toml, load_config
from animesh.app.kiosk.kiosk import Kiosk
from animesh.app.kiosk.service import unit_text
from animesh.app.kiosk.visitors import plan_visits
from animesh.engine.errors import UserError
from animesh.engine.jit import warm_up
from animesh.systems.render.renderer import display_available


def add_arguments(p) -> None:
    p.add_argument("--config", help="the kiosk's TOML file (docs/kiosk.md)")
    p.add_argument("--print-service", action="store_true", help="print the systemd unit that keeps the kiosk running")
    p.add_argument("--scope", choices=("user", "system"), default="user",
                   help="with --print-service: a systemctl --user unit (default) or a system unit")
    p.add_argument("--print-config", action="store_true", help="print a config with every key at its default")
    p.add_argument("--check", action="store_true", help="read the config, say what is wrong, and stop")
    p.add_argument("--seconds", type=argtypes.finite_float(0, 30 * 24 * 3600, lo_open=True, wall_clock=True), help="stop after this many seconds (default: only the exit keys stop it)")
    p.add_argument("--simulate", type=argtypes.integer(0, 2**31 - 1), metavar="SEED", help="simulated visitors instead of the configured devices")
    p.add_argument("--fast", action="store_true", help="with --simulate: headless, as fast as the CPU goes "
                                                       "(needs --seconds); prints the run's figures")
    p.add_argument("--headless", action="store_true", help="no window (frames are still drawn, e.g. for --screenshots)")
    p.add_argument("--windowed", action="store_true", help="a window instead of full screen (trying it out)")
    p.add_argument("--screenshots", metavar="DIR", type=argtypes.output_dir(), help="write DIR/SCREEN.png the first time each screen shows")
    p.add_argument("--test-stall", type=argtypes.finite_float(0, 3600, wall_clock=True), metavar="S", help="hang the frame loop after S seconds (to check that "
                                                                  "the watchdog and the service restart it)")


def run(args) -> int:
    if args.print_config:
        sys.stdout.write(example_toml())
        return 0
    if not args.config:
        raise UserError("give --config kiosk.toml (animesh kiosk --print-config writes one with every default)")
    cfg = load_config(args.config)
    if args.print_service:
        sys.stdout.write(unit_text(args.config, args.scope))
        return 0
    if args.check:
        problems, notes = check_config(cfg, empty=cfg.empty)
        if problems:
            # One line: the first problem, and how many more (each names its table and key).
            rest = [p.removeprefix(f"{args.config}: ") for p in problems[1:]]
            more = f" (and {len(rest)} more: {'; '.join(rest)})" if rest else ""
            raise UserError(problems[0] + more)
        for n in notes:
            print(f"{args.config}: {n}")
        print(f"{args.config}: ok ({len(cfg.creatures)} creatures, {len(cfg.devices)} devices, "
              f"state in {cfg.state_dir})")
        return 0
    if args.seconds is not None and not args.seconds > 0:
        raise UserError(f"--seconds {args.seconds}: must be > 0")
    if args.fast and (args.simulate is None or args.seconds is None):
        raise UserError("--fast needs --simulate SEED and --seconds S")
    if args.windowed:
        cfg.screen.fullscreen = False
    warm_up()
    plan = None
    if args.simulate is not None:
        # A day of visitors; the run stops whenever --seconds says (mid-visit, maybe).
        plan = plan_visits(24 * 3600.0, seed=args.simulate, gesture=cfg.kiosk.cycle_gesture)
    window = not (args.headless or args.fast)
    if window:
        ok, why = display_available()
        if not ok:  # exit (the service tries again once the display is up): never run blind
            raise UserError(f"no screen: {why} (--headless runs the kiosk without one)")
    kiosk = Kiosk(cfg, plan=plan, window=window, draw=not args.fast or bool(args.screenshots),
                  screenshots=args.screenshots, stall_at=args.test_stall, watchdog=not args.fast, lazy=args.fast)
    if args.fast:
        try:
            figures = kiosk.run_simulated(args.seconds)
            figures.update(visits=kiosk.director.visits, visitors=kiosk.director.visitors,
                           screens=kiosk.director.screens, logs=kiosk.logs.sizes())
        finally:
            kiosk.close("ran the simulation asked for", 0)
        print(json.dumps(figures))
        return 0
    return kiosk.run(args.seconds)
