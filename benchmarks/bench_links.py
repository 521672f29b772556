"""Realtime middleware figures against the raw Zenoh floor, in one run.

For each rate (20, 50, 100 Hz):
- floor: two zenoh-python processes on loopback, configured like the services (peers, a direct
  link, the same publisher settings), one 400-byte message per period stamped with time.time_ns()
  just before the put; one-way latency = receive time - stamp (same host, same clock);
- usvcosim: the give-way scenario in realtime, controller and COLAV per vessel, in the placement
  `--processes` gives (auto, the default, is per-vessel in realtime: each vessel's plant, controller
  and COLAV in one process, traffic and the recorder one each, and the runner; per-service: 8 service
  processes) and a zero-delay radio link: the transport latency of the radio link
  (a message's header stamp to its arrival in the receiving service), tick jitter, deadline misses;
- loaded floor: the same floor measured again while the usvcosim run goes (a process of the
  benchmark's own, started with the run): what Zenoh itself gives on this machine under the run's
  load, the oracle for how much of the transport is the middleware's and how much the machine's;
- working floor: the same raw pair once more, its two processes scheduled as the run's loop processes
  are (`--priority`; Zenoh's threads a step above the main one, the GIL switch interval of
  `priority.favour_receivers`), the sender putting 0.3 ms after each tick (a plant's step) and the
  receiver's main thread working off each tick in Python for as long as the run's step took (its
  `step_wall_p50_ms`): what Zenoh gives a Python process that is busy with the same tick when the
  message arrives, as the run's receiving services are;
- emulated: the same with a 10 ms radio delay: what comes back (link latency) against 10 ms +
  transport.

- scheduling: the loop's processes under SCHED_FIFO where the host allows it (`--priority`, what
  `deployment.realtime_priority` gives; auto, the default: 20 as root or with CAP_SYS_NICE), the floor's
  processes and the runner's normal;
- idle polling (`--idle-poll`, what `deployment.idle_poll` gives; auto, the default: as root): the CPUs
  kept out of idle states while the loop's processes run. It is system-wide, so where the run gets it
  the benchmark holds it too, for its whole length: the floors are measured under the same idle policy.

- `--netns` (root): the run on hosts of their own (`usvcosim run --netns`: the shore and each vessel a network
  namespace with its router, joined by a bridge), so the radio link crosses frigg's router, the LAN, the
  shore's router, the LAN again and odin's router; its floor is raw zenoh-python across the same path, in the
  same run: three plain routers in namespaces of the same shape (`usvcosim router`, no authentication), a
  sender a client of frigg's, a receiver a client of odin's, one 400-byte message per period.

    python benchmarks/bench_links.py [--duration 10] [--rates 20,50,100] [--processes auto|per-service|per-vessel]
        [--priority auto|0|N] [--idle-poll auto|on|off] [--netns]
"""

from __future__ import annotations

import argparse
import json
import multiprocessing as mp
import subprocess
import sys
import tempfile
import time
import uuid
from pathlib import Path
from typing import Any

from usvcosim.contracts.scenario_file import load_scenario
from usvcosim.services import kinds
from usvcosim.services.runtime import priority as scheduling
from usvcosim.services.runtime.runner import run_scenario

ROOT = Path(__file__).resolve().parents[1]
PAYLOAD = 400  # bytes: about a VesselState


def _pct(values: list[float], q: float) -> float:
    v = sorted(values)
    return v[min(len(v) - 1, int(round(q / 100 * (len(v) - 1))))] if v else float("nan")


def _until(t: float) -> None:
    """Wait for time.time() == t: sleeping, the last millisecond in short naps."""
    while (left := t - time.time()) > 0:
        time.sleep(min(left, 0.0005) if left > 0.001 else 0)


def _work(seconds: float) -> None:
    """Python bytecode for `seconds`, holding the GIL as a core's step does."""
    end = time.perf_counter() + seconds
    x = 0.0
    while time.perf_counter() < end:
        for i in range(50):
            x += i * 0.5


def _receiver(listen: str, sender: str, ready: Any, out: Any, n: int, ticks: Any, period: float, work_s: float,
              prio: int) -> None:
    """The floor's receiving process (`ready`, `out`, `ticks`: its spawn context's Event and Queues)."""
    import zenoh

    from usvcosim.services.runtime.session import configure_runtime, peer_config

    scheduling.apply(prio)
    configure_runtime()
    got: list[float] = []
    with zenoh.open(peer_config(sender, listen=listen)) as s:
        def on(sample: zenoh.Sample) -> None:
            now = time.time_ns()
            sent = int.from_bytes(sample.payload.to_bytes()[:8], "little")
            got.append((now - sent) / 1e6)

        sub = s.declare_subscriber("floor/data", on)
        scheduling.favour_receivers()
        ready.set()
        t0 = ticks.get(timeout=60)
        deadline = time.monotonic() + 120
        k = 0
        while len(got) < n and time.monotonic() < deadline:
            if work_s > 0:  # working off each tick, as the run's services do
                _until(t0 + k * period)
                _work(work_s)
                k += 1
            else:
                time.sleep(0.05)
        sub.undeclare()
    out.put(got[:n])


def floor(rate_hz: float, n: int, work_ms: float = 0.0, prio: int = 0) -> tuple[float, float]:
    """One-way latency p50, p99 [ms] of one message per period between two peer processes. With
    `work_ms`, the working floor: both under SCHED_FIFO `prio` (0: normal), the sender putting 0.3 ms after
    each tick and the receiver working `work_ms` of Python from each tick. With `prio`, this process (every
    thread of it, Zenoh's included) stays under SCHED_FIFO: call it in a process of its own
    (`working_floor`)."""
    import zenoh

    from usvcosim.services.runtime.session import configure_runtime, free_ports, peer_config, publisher

    ctx = mp.get_context("spawn")
    listen, sender = (f"tcp/127.0.0.1:{port}" for port in free_ports(2))
    period = 1.0 / rate_hz
    ready, out, ticks = ctx.Event(), ctx.Queue(), ctx.Queue()
    p = ctx.Process(target=_receiver, args=(listen, sender, ready, out, n, ticks, period, work_ms / 1e3, prio))
    p.start()
    ready.wait(30)
    configure_runtime()
    scheduling.apply(prio)
    with zenoh.open(peer_config(listen, listen=sender)) as s:
        pub = publisher(s, "floor/data")
        time.sleep(0.5)  # routes
        start = time.time() + 0.05
        ticks.put(start)
        pad = bytes(PAYLOAD - 8)
        after = 0.0003 if work_ms > 0 else 0.0
        for k in range(n + 20):
            _until(start + k * period + after)
            pub.put(time.time_ns().to_bytes(8, "little") + pad)
        got = out.get(timeout=60)
    p.join(10)
    return _pct(got, 50), _pct(got, 99)


def _floor_child(out: Any, after_s: float, rate_hz: float, n: int, work_ms: float, prio: int) -> None:
    time.sleep(after_s)
    out.put(floor(rate_hz, n, work_ms, prio))


def floor_apart(rate_hz: float, n: int, work_ms: float = 0.0, prio: int = 0, after_s: float = 0.0) -> Any:
    """`floor` in a spawned process, started now, measuring after `after_s`; returns (process, queue) for
    `floor_result`. The benchmark's own process, which hosts the runs' router and clock, keeps its Zenoh
    sessions and its scheduling (SCHED_FIFO spreads to every thread of the process that takes it, Zenoh's
    too, and would stay there for the runs after)."""
    ctx = mp.get_context("spawn")
    out = ctx.Queue()
    p = ctx.Process(target=_floor_child, args=(out, after_s, rate_hz, n, work_ms, prio))
    p.start()
    return p, out


def floor_result(started: Any, timeout_s: float = 180.0) -> tuple[float, float]:
    p, out = started
    try:
        return out.get(timeout=timeout_s)
    finally:
        p.join(30)


def working_floor(rate_hz: float, n: int, work_ms: float, prio: int) -> tuple[float, float]:
    """The working floor (`floor` with `work_ms` and `prio`), in a process of its own."""
    return floor_result(floor_apart(rate_hz, n, work_ms, prio))


def measure_loaded(rate_hz: float, duration: float, tmp: Path, processes: str,
                   priority: str = "auto", idle_poll: str = "auto") -> tuple[dict, tuple[float, float]]:
    """`measure` with the floor measured at the same time, in a process of its own (a spawned one: the
    benchmark's Zenoh sessions stay out of the run's process)."""
    start_after = 2.0  # the run's start-up (interpreters, sessions) before its first tick
    n = max(50, int(rate_hz * max(1.0, duration - start_after - 1.0)))  # ends before the run does
    started = floor_apart(rate_hz, n, after_s=start_after)
    try:
        r = measure(rate_hz, duration, tmp, processes=processes, priority=priority, idle_poll=idle_poll)
    except BaseException:
        started[0].join(30)  # the floor ends by itself: n messages, bounded waits
        raise
    return r, floor_result(started, timeout_s=120)


def scenario(rate_hz: float, duration: float, delay_s: float = 0.0, processes: str = "per-service",
             priority: str = "auto", idle_poll: str = "auto") -> Any:
    return load_scenario(ROOT / "scenarios" / "thesis" / "give-way.toml", [
        'simulation.mode="realtime"', f"simulation.step_s={1.0 / rate_hz}", f"simulation.duration_s={duration}",
        "simulation.real_time_factor=1.0", 'formation.placement="per-vessel"', 'colav.placement="per-vessel"',
        f"links.radio.delay_s={delay_s}", f'deployment.processes="{processes}"',
        f"deployment.realtime_priority={json.dumps(priority) if priority == 'auto' else priority}",
        f'deployment.idle_poll="{idle_poll}"'])


def measure(rate_hz: float, duration: float, tmp: Path, delay_s: float = 0.0, processes: str = "per-service",
            priority: str = "auto", idle_poll: str = "auto") -> dict:
    sc = scenario(rate_hz, duration, delay_s, processes, priority, idle_poll)
    s = run_scenario(sc, tmp / f"rt{rate_hz:g}-{delay_s:g}-{processes}", plots=False).summary
    radio = (s.links or {})["radio"]
    return {"jitter_p99": s.timing.tick_jitter_p99_ms, "misses": s.timing.deadline_misses,
            "transport_p50": radio.transport_p50_ms, "transport_p99": radio.transport_p99_ms,
            "link_p50": radio.latency_p50_ms, "link_p99": radio.latency_p99_ms, "steps": s.steps,
            "step_p50": s.timing.step_wall_p50_ms,
            "completed": s.completed, "processes": len({v.pid for v in s.services.values()}) + 1,
            "scheduling": ", ".join(sorted({f"{v.scheduling}" for v in s.services.values()}))}


# --- across hosts of their own (--netns) ----------------------------------------------------------------

def _netns_receiver(endpoint: str, n: int) -> None:
    """The netns floor's receiver (inside odin's namespace): a client of odin's router; prints `ready`, then
    the n one-way latencies (ms) as JSON."""
    import zenoh

    from usvcosim.services.runtime.session import configure_runtime, peer_config

    configure_runtime()
    got: list[float] = []
    with zenoh.open(peer_config(endpoint)) as s:
        sub = s.declare_subscriber("floor/data", lambda sample: got.append(
            (time.time_ns() - int.from_bytes(sample.payload.to_bytes()[:8], "little")) / 1e6))
        print("ready", flush=True)
        deadline = time.monotonic() + 120
        while len(got) < n and time.monotonic() < deadline:
            time.sleep(0.05)
        sub.undeclare()
    print(json.dumps(got[:n]), flush=True)


def _netns_sender(endpoint: str, n: int, rate_hz: float) -> None:
    """The netns floor's sender (inside frigg's namespace): a client of frigg's router, n + 20 messages."""
    import zenoh

    from usvcosim.services.runtime.session import configure_runtime, peer_config, publisher

    configure_runtime()
    with zenoh.open(peer_config(endpoint)) as s:
        pub = publisher(s, "floor/data")
        time.sleep(1.0)  # routes through three routers
        start, pad = time.time() + 0.05, bytes(PAYLOAD - 8)
        for k in range(n + 20):
            _until(start + k / rate_hz)
            pub.put(time.time_ns().to_bytes(8, "little") + pad)


def netns_floor(rate_hz: float, n: int) -> tuple[float, float]:
    """One-way latency p50, p99 [ms] from a client of frigg's router to a client of odin's, through the shore's:
    the path the run's radio link takes, on hosts of the same shape, with plain routers."""
    from usvcosim.services.runtime import netns
    from usvcosim.services.runtime.netns import SHORE, Topology

    t = Topology.plan(f"bench-floor-{uuid.uuid4().hex[:8]}", ["odin", "frigg"])
    py = [sys.executable, "-m", "usvcosim"]
    routers: list[subprocess.Popen] = []
    netns.create(t)
    try:
        shore = f"tcp/{t.hosts[SHORE].address}:7447"
        for host, h in t.hosts.items():
            where = ["--listen", shore] if host == SHORE else [
                "--listen", "tcp/127.0.0.1:7447", "--listen", f"tcp/{h.address}:7447", "--connect", shore]
            routers.append(subprocess.Popen([*t.prefix(host), *py, "router", *where], stdout=subprocess.PIPE,
                                            text=True))
        for r in routers:
            assert r.stdout is not None and "listening" in r.stdout.readline()
        me = [sys.executable, str(Path(__file__).resolve())]
        recv = subprocess.Popen([*t.prefix("odin"), *me, "--netns-floor-receiver", "tcp/127.0.0.1:7447", str(n)],
                                stdout=subprocess.PIPE, text=True)
        assert recv.stdout is not None and recv.stdout.readline().strip() == "ready"
        subprocess.run([*t.prefix("frigg"), *me, "--netns-floor-sender", "tcp/127.0.0.1:7447", str(n), str(rate_hz)],
                       check=True, timeout=120)
        got = json.loads(recv.stdout.readline())
        recv.wait(30)
        return _pct(got, 50), _pct(got, 99)
    finally:
        for r in routers:
            r.terminate()
        netns.destroy(t)


def measure_netns(rate_hz: float, duration: float, tmp: Path, processes: str) -> dict:
    """The give-way scenario across hosts of their own (`usvcosim run --netns`), zero radio delay."""
    out = tmp / f"netns-{rate_hz:g}"
    overrides = ['simulation.mode="realtime"', f"simulation.step_s={1.0 / rate_hz}",
                 f"simulation.duration_s={duration}", 'formation.placement="per-vessel"',
                 'colav.placement="per-vessel"', "links.radio.delay_s=0.0", f'deployment.processes="{processes}"']
    sets = [a for o in overrides for a in ("--set", o)]
    subprocess.run([sys.executable, "-m", "usvcosim", "run", str(ROOT / "scenarios" / "thesis" / "give-way.toml"),
                    "--netns", "--quiet", "--no-plots", "--out", str(out), *sets], check=True, timeout=duration + 180)
    s = json.loads((out / "summary.json").read_text())
    radio = s["links"]["radio"]
    return {"transport_p50": radio["transport_p50_ms"], "transport_p99": radio["transport_p99_ms"],
            "misses": s["timing"]["deadline_misses"], "jitter_p99": s["timing"]["tick_jitter_p99_ms"],
            "completed": s["completed"]}


def netns_loaded(rate_hz: float, duration: float, tmp: Path, processes: str) -> tuple[dict, tuple[float, float]]:
    """`measure_netns` with the netns floor measured while the run goes (its hosts apart, the machine shared):
    what Zenoh across that path gives under the run's load."""
    import threading

    start_after = 4.0  # the run's namespaces, routers and interpreters before its first tick
    n = max(50, int(rate_hz * max(1.0, duration - start_after - 2.0)))
    got: dict[str, tuple[float, float]] = {}

    def loaded() -> None:
        time.sleep(start_after)
        got["floor"] = netns_floor(rate_hz, n)

    t = threading.Thread(target=loaded)
    t.start()
    try:
        r = measure_netns(rate_hz, duration, tmp, processes)
    finally:
        t.join(180)
    return r, got["floor"]


def netns_main(rates: list[float], duration: float, processes: str) -> None:
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for hz in rates:
            n = int(min(2000, max(200, hz * duration)))
            f50, f99 = netns_floor(hz, n)
            r, (l50, l99) = netns_loaded(hz, duration, Path(tmp), processes)
            rows.append((hz, f50, f99, r, l50, l99))
    print(f"realtime across hosts of their own (--netns), give-way scenario, {processes}; floor: raw zenoh-python, "
          "a client of frigg's router to a client of odin's through the shore's, 400 B, the same rate, alone and "
          "while the run goes (loaded)")
    print(f"{'rate':>6s} {'floor p50':>10s} {'floor p99':>10s} {'transp p50':>11s} {'transp p99':>11s} "
          f"{'x p50':>6s} {'x p99':>6s} {'loaded p50':>11s} {'loaded p99':>11s} {'jitter p99':>11s} {'misses':>7s}")
    for hz, f50, f99, r, l50, l99 in rows:
        print(f"{hz:6.0f} {f50:10.3f} {f99:10.3f} {r['transport_p50']:11.3f} {r['transport_p99']:11.3f} "
              f"{r['transport_p50'] / f50:6.2f} {r['transport_p99'] / f99:6.2f} {l50:11.3f} {l99:11.3f} "
              f"{r['jitter_p99']:11.3f} {r['misses']:7d}{'' if r['completed'] else '  (did not complete)'}")
    print("(ms; x = usvcosim transport / idle floor across the same path; goal p50 <= 1.5x, p99 <= 2x; loaded: the "
          "floor while the run goes)")


def floor_repeatability(rates: list[float], duration: float, repeat: int) -> None:
    """The idle floor `repeat` times per rate, back to back, and the ratio of each p99 to the one before."""
    print(f"the idle floor, {repeat} times at each rate, back to back ({duration:g} s each; ms)")
    for hz in rates:
        n = int(min(2000, max(200, hz * duration)))
        p99 = [floor(hz, n)[1] for _ in range(repeat)]
        ratios = [max(a, b) / min(a, b) for a, b in zip(p99, p99[1:], strict=False)]
        print(f"{hz:6.0f} Hz  p99 {' '.join(f'{v:.3f}' for v in p99)}  consecutive ratio "
              f"{' '.join(f'{r:.2f}' for r in ratios)}  (max {max(ratios, default=1.0):.2f})")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--duration", type=float, default=10.0)
    parser.add_argument("--rates", default="20,50,100")
    parser.add_argument("--processes", default="auto", choices=["auto", "per-service", "per-vessel"],
                        help="deployment.processes: per-vessel (what auto gives a realtime run) puts each vessel's "
                        "plant, controller and COLAV in one process (the radio link between the vessels still "
                        "crosses the bus)")
    parser.add_argument("--priority", default="auto", help="deployment.realtime_priority: auto, 0 (normal "
                        "scheduling) or a SCHED_FIFO priority 1-99")
    parser.add_argument("--idle-poll", default="auto", choices=["auto", "on", "off"],
                        help="deployment.idle_poll: the CPUs kept out of idle states while the run goes")
    parser.add_argument("--floor-repeat", type=int, default=0, metavar="N",
                        help="only the idle floor, N times at each rate, back to back: how far the oracle itself "
                        "moves between two measurements a few seconds apart")
    parser.add_argument("--netns", action="store_true", help="across hosts of their own (root): the run with "
                        "--netns against raw Zenoh across the same routers and LAN")
    parser.add_argument("--netns-floor-receiver", nargs=2, help=argparse.SUPPRESS)
    parser.add_argument("--netns-floor-sender", nargs=3, help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.netns_floor_receiver:
        _netns_receiver(args.netns_floor_receiver[0], int(args.netns_floor_receiver[1]))
        return
    if args.netns_floor_sender:
        endpoint, n, hz = args.netns_floor_sender
        _netns_sender(endpoint, int(n), float(hz))
        return
    rates = [float(r) for r in args.rates.split(",")]
    if args.netns:
        netns_main(rates, args.duration, args.processes)
        return
    sc = scenario(rates[0], args.duration, processes=args.processes, priority=args.priority, idle_poll=args.idle_poll)
    loop = [i for i in kinds.service_instances(sc) if not kinds.kind_of(i).observer]
    polling = scheduling.will_poll(sc, loop)
    prio = scheduling.wanted(sc, loop)
    if polling:
        scheduling.hold_idle_poll()  # the floors under the run's idle policy (it is system-wide)
    if args.floor_repeat:
        floor_repeatability(rates, args.duration, args.floor_repeat)
        return
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for hz in rates:
            n = int(min(2000, max(200, hz * args.duration)))
            f50, f99 = floor(hz, n)
            r, (l50, l99) = measure_loaded(hz, args.duration, Path(tmp), args.processes, args.priority,
                                           args.idle_poll)
            w50, w99 = working_floor(hz, n, r["step_p50"] or 0.0, prio)
            e = measure(hz, args.duration, Path(tmp), delay_s=0.010, processes=args.processes, priority=args.priority,
                        idle_poll=args.idle_poll)
            rows.append((hz, f50, f99, r, e, l50, l99, w50, w99))
    print(f"realtime, give-way scenario, {args.processes}: {rows[0][3]['processes']} processes with the runner, "
          f"services scheduled {rows[0][3]['scheduling']} (realtime_priority {args.priority}, idle_poll "
          f"{args.idle_poll}: {'the CPUs polling' if polling else 'idle states'} throughout); "
          "floor: raw zenoh-python one-way, same rate, 400 B, alone and during the run (loaded)")
    print(f"{'rate':>6s} {'floor p50':>10s} {'floor p99':>10s} {'transp p50':>11s} {'transp p99':>11s} "
          f"{'x p50':>6s} {'x p99':>6s} {'loaded p50':>11s} {'loaded p99':>11s} {'step p50':>9s} "
          f"{'working p50':>12s} {'working p99':>12s} {'jitter p99':>11s} {'misses':>7s} {'10ms link p50':>14s}")
    for hz, f50, f99, r, e, l50, l99, w50, w99 in rows:
        print(f"{hz:6.0f} {f50:10.3f} {f99:10.3f} {r['transport_p50']:11.3f} {r['transport_p99']:11.3f} "
              f"{r['transport_p50'] / f50:6.2f} {r['transport_p99'] / f99:6.2f} {l50:11.3f} {l99:11.3f} "
              f"{r['step_p50'] or 0.0:9.3f} {w50:12.3f} {w99:12.3f} {r['jitter_p99']:11.3f} {r['misses']:7d} "
              f"{e['link_p50']:14.3f}")
    print("(ms; x = usvcosim transport / floor; loaded: the floor measured while the run goes; working: the floor "
          f"with the run's scheduling (SCHED_FIFO {prio}: 0 is normal), the receiver working off each tick for the "
          "run's step p50; misses: barrier members' steps not done by the next tick, over "
          f"{args.duration:g} s)")


if __name__ == "__main__":
    main()
