"""Browser sessions on one server: does every tab keep real time, and how fast is a gain?

Features demonstrated: N tabs of exactly the kind a browser gets (the server builds a
Session, its GUI, 3D scene and plots for each, and streams them), with the "browsers"
being websocket probe clients (lab.app.probe) in a separate process, so the server
process does only server work; and the latency from a GUI event (a Kp slider value
arriving over the websocket) to the first servo cycle computed with the new gain.

    python benchmarks/bench_sessions.py                     # the sweep in benchmarks/README.md
    python benchmarks/bench_sessions.py --lesson multi-joint --tabs 8 --window 10
    python benchmarks/bench_sessions.py --mode sessions     # Session objects only, no viser

A session keeps real time when, over the measuring window, it simulated at least 98 %
of the wall time (times its speed, 1x here) and never fell MAX_LAG behind.
"""

from __future__ import annotations

import argparse
import multiprocessing as mp
import os
import statistics
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

KEEPS_REAL_TIME = 0.98
SWEEP = {"pd-horizontal": [1, 10, 20, 30], "multi-joint": [1, 4, 8, 12], "task-space": [4, 8]}


# --- the "browsers": probe clients in their own process -------------------------------------


def _browsers(url: str, n: int, conn) -> None:
    from lab.app.probe import ProbeClient

    clients = [ProbeClient(url) for _ in range(n)]
    conn.send("connected")
    while True:
        msg = conn.recv()
        if msg[0] == "set":
            _, i, uuid, value = msg
            conn.send(clients[i].set_value(uuid, value))
        elif msg[0] == "stats":
            conn.send(sum(c.received_bytes for c in clients))
        else:
            break
    for c in clients:
        c.close()
    conn.send("closed")


def _delta(after, before):
    return (
        after.sim_advanced - before.sim_advanced,
        after.wall_running - before.wall_running,
        after.slips - before.slips,
        after.step_time - before.step_time,
        after.tick_time - before.tick_time,
    )


def bench_tabs(lesson_id: str, n: int, window: float, lite: bool = False) -> dict:
    """N probe tabs on one LabServer; measure real time and gain latency over `window` s."""
    import copy

    from lab.app.server import LabServer
    from lab.app.session import COMPLETE
    from lab.lessons import load_lesson

    lesson = load_lesson(lesson_id)  # its own duration: a completed run is restarted (below)
    srv = LabServer(lesson_id, port=0, lite=lite)
    parent, child = mp.Pipe()
    proc = mp.get_context("spawn").Process(target=_browsers, args=(srv.url, n, child), daemon=True)
    t_start = time.perf_counter()
    proc.start()
    try:
        assert parent.recv() == "connected"
        tabs = srv.wait_for_tabs(n, timeout=120)
        # let every tab finish its start-up analysis (variants run headless once)
        end = time.monotonic() + 120
        while time.monotonic() < end and not all(t.session.analysis.variants_done for t in tabs):
            time.sleep(0.1)
        t_ready = time.perf_counter() - t_start
        tabs = sorted(tabs, key=lambda t: t.client.client_id)
        order = {t.client.client_id: i for i, t in enumerate(tabs)}  # probe i is the i-th connection
        for t in tabs:
            t.session.reset()
        time.sleep(1.0)
        before = [copy.copy(t.session.stats) for t in tabs]
        cpu0, w0 = time.process_time(), time.perf_counter()
        bytes0 = _ask(parent, ("stats",))
        latencies, inside = [], []
        next_event = time.perf_counter() + 0.5
        k = 0
        while time.perf_counter() - w0 < window:
            for t in tabs:  # a student pressing Reset at the end of each run
                if t.session.state == COMPLETE:
                    t.session.reset()
            if time.perf_counter() >= next_event:
                tab = tabs[k % n]
                slider = tab.gain_slider("kp")
                value = float(slider.value) * (1.02 if k % 2 == 0 else 1 / 1.02)
                seen = len(tab.session.gain_applied_at)
                sent = _ask(parent, ("set", order[tab.client.client_id], slider._impl.uuid, value))
                t_wait = time.perf_counter() + 1.0
                while len(tab.session.gain_applied_at) == seen and time.perf_counter() < t_wait:
                    time.sleep(0.002)  # the timestamp is recorded by the session: polling slowly loses nothing
                if len(tab.session.gain_applied_at) > seen:
                    latencies.append(tab.session.gain_applied_at[-1] - sent)
                    inside.append(tab.session.gain_latencies[-1])
                k += 1
                next_event += 0.25 if n > 1 else 0.5
            time.sleep(0.005)
        wall = time.perf_counter() - w0
        cpu = time.process_time() - cpu0
        bytes1 = _ask(parent, ("stats",))
        after = [copy.copy(t.session.stats) for t in tabs]
        rows = [_delta(a, b) for a, b in zip(after, before)]
        factors = [sim / w if w > 0 else 0.0 for sim, w, *_ in rows]
        slips = [s for _, _, s, _, _ in rows]
        keeps = [f >= KEEPS_REAL_TIME and s == 0 for f, s in zip(factors, slips)]
        step_ms = statistics.mean(r[3] for r in rows) / window * 1e3  # ms of stepping per wall s
        tick_ms = statistics.mean(r[4] for r in rows) / window * 1e3
        return {
            "lesson": lesson_id,
            "robot": lesson.robot,
            "tabs": n,
            "window_s": window,
            "keep_real_time": sum(keeps),
            "min_factor": min(factors),
            "mean_factor": statistics.mean(factors),
            "slips": sum(slips),
            "cpu_cores": cpu / wall,
            "ready_s": t_ready,
            "step_ms_per_s": step_ms,
            "draw_ms_per_s": tick_ms,
            "send_kB_per_tab_s": (bytes1 - bytes0) / 1024 / wall / n,
            "latency_ms": sorted(x * 1e3 for x in latencies),
            "callback_latency_ms": sorted(x * 1e3 for x in inside),
        }
    finally:
        try:
            parent.send(("quit",))
            parent.recv()
        except (EOFError, OSError, BrokenPipeError):
            pass
        proc.join(10)
        srv.stop()


def _ask(conn, msg):
    conn.send(msg)
    return conn.recv()


def bench_sessions(lesson_id: str, n: int, window: float) -> dict:
    """N bare Sessions (no viser, no drawing): the simulation's own share."""
    import copy

    from lab.app.session import COMPLETE, Session
    from lab.lessons import load_lesson

    lesson = load_lesson(lesson_id)
    sessions = [Session(lesson, analysis=False).start() for _ in range(n)]
    try:
        time.sleep(1.0)
        before = [copy.copy(s.stats) for s in sessions]
        cpu0, w0 = time.process_time(), time.perf_counter()
        latencies = []
        k = 0
        while time.perf_counter() - w0 < window:
            for other in sessions:
                if other.state == COMPLETE:
                    other.reset()
            s = sessions[k % n]
            seen = len(s.gain_latencies)
            s.set_gains(kp=float(s.built.controller.kp if s.built.plant.scalar else s.built.controller.kp[0]) * 1.01)
            t_wait = time.perf_counter() + 1.0
            while len(s.gain_latencies) == seen and time.perf_counter() < t_wait:
                time.sleep(0.0005)
            if len(s.gain_latencies) > seen:
                latencies.append(s.gain_latencies[-1])
            k += 1
            time.sleep(0.25)
        wall = time.perf_counter() - w0
        cpu = time.process_time() - cpu0
        rows = [_delta(a, b) for a, b in zip([copy.copy(s.stats) for s in sessions], before)]
        factors = [sim / w if w > 0 else 0.0 for sim, w, *_ in rows]
        slips = [r[2] for r in rows]
        return {
            "lesson": lesson_id,
            "robot": lesson.robot,
            "tabs": n,
            "window_s": window,
            "keep_real_time": sum(f >= KEEPS_REAL_TIME and s == 0 for f, s in zip(factors, slips)),
            "min_factor": min(factors),
            "mean_factor": statistics.mean(factors),
            "slips": sum(slips),
            "cpu_cores": cpu / wall,
            "ready_s": 0.0,
            "step_ms_per_s": statistics.mean(r[3] for r in rows) / window * 1e3,
            "draw_ms_per_s": 0.0,
            "send_kB_per_tab_s": 0.0,
            "latency_ms": sorted(x * 1e3 for x in latencies),
            "callback_latency_ms": sorted(x * 1e3 for x in latencies),
        }
    finally:
        for s in sessions:
            s.close()


def _pct(xs: list[float], p: float) -> float:
    if not xs:
        return float("nan")
    return xs[min(len(xs) - 1, round(p * (len(xs) - 1)))]


def print_row(r: dict) -> None:
    lat, cb = r["latency_ms"], r.get("callback_latency_ms", [])
    print(
        f"| {r['robot']} ({r['lesson']}) | {r['tabs']} | {r['keep_real_time']}/{r['tabs']} | "
        f"{r['min_factor']:.3f} | {r['slips']} | {r['cpu_cores']:.2f} | {r['step_ms_per_s']:.1f} | "
        f"{r['draw_ms_per_s']:.1f} | {r['send_kB_per_tab_s']:.0f} | "
        f"{_pct(lat, 0.5):.1f} / {_pct(lat, 0.95):.1f} / {max(lat) if lat else float('nan'):.1f} ({len(lat)}) | "
        f"{_pct(cb, 0.5):.1f} / {_pct(cb, 0.95):.1f} |",
        flush=True,
    )


HEADER = (
    "| robot (lesson) | tabs | keep real time | worst factor | slips | CPU cores | "
    "step ms/s per tab | draw ms/s per tab | sent kB/s per tab | gain latency ms p50 / p95 / max (events) | "
    "of which callback -> step p50 / p95 |\n"
    "|---|---|---|---|---|---|---|---|---|---|---|"
)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--lesson", default=None, help="one lesson id (default: the sweep)")
    p.add_argument("--tabs", type=int, nargs="*", default=None, help="numbers of tabs to try")
    p.add_argument("--window", type=float, default=10.0, help="measuring window [s]")
    p.add_argument("--mode", choices=["tabs", "sessions"], default="tabs")
    p.add_argument("--lite", action="store_true", help="serve in the light rendering mode")
    args = p.parse_args()
    plan = {args.lesson: args.tabs or SWEEP.get(args.lesson, [1])} if args.lesson else SWEEP
    if args.tabs and not args.lesson:
        plan = {k: args.tabs for k in SWEEP}
    print(
        f"# bench_sessions: mode={args.mode}, window={args.window:g} s, {os.cpu_count()} cores, "
        f"{time.strftime('%Y-%m-%d %H:%M')}",
        flush=True,
    )
    print(HEADER, flush=True)
    for lesson_id, counts in plan.items():
        for n in counts:
            r = (
                bench_tabs(lesson_id, n, args.window, args.lite)
                if args.mode == "tabs"
                else bench_sessions(lesson_id, n, args.window)
            )
            print_row(r)


if __name__ == "__main__":
    main()
