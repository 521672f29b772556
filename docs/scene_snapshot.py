"""Draw one frame of a run's `/scene` channel (foxglove.SceneUpdate) top-down, as a 3-D panel seen from
above shows it: the picture of the scene in the README (docs/scene.png).

    python docs/scene_snapshot.py RUN_DIR [--at SECONDS] [--out docs/scene.png] [--span METRES]

It reads what a viewer reads: the protobuf messages of `recording.mcap` (the live view sends the same
channel), decoded with the descriptors the file carries, and draws every primitive it holds (cubes,
cylinders, lines, texts) at its pose; nothing is taken from the scenario or the CSV. Needs `protobuf`
(in the test extra). A Foxglove or Lichtblick window could not be captured on the development machine
(neither app can be installed offline), so this stands in for a screenshot.
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
from matplotlib.patches import Circle, Polygon

from usvcosim.services.results.recording import read_messages


def scenes(mcap: Path) -> list[tuple[float, object]]:
    """(simulated time, decoded SceneUpdate) of every frame on /scene."""
    from google.protobuf import descriptor_pb2, descriptor_pool, message_factory
    from mcap.reader import make_reader

    with open(mcap, "rb") as f:
        summary = make_reader(f).get_summary()
    schema = next(s for s in summary.schemas.values() if s.name == "foxglove.SceneUpdate")
    pool = descriptor_pool.DescriptorPool()
    for file in descriptor_pb2.FileDescriptorSet.FromString(schema.data).file:
        pool.Add(file)
    cls = message_factory.GetMessageClass(pool.FindMessageTypeByName("foxglove.SceneUpdate"))
    return [(m.log_time / 1e9, cls.FromString(m.data)) for ch, m in read_messages(mcap) if ch.topic == "/scene"]


def _xy(p) -> tuple[float, float]:
    """World (x north, y west) to the page (east right, north up)."""
    return -p.y, p.x


def _yaw(q) -> float:
    return 2.0 * math.atan2(q.z, q.w)


def _rgba(c) -> tuple[float, float, float, float]:
    return c.r, c.g, c.b, c.a


def draw(update, t: float, out: Path, span: float | None) -> None:
    fig, ax = plt.subplots(figsize=(8, 8), facecolor="#15171c")
    ax.set_facecolor("#1e2127")
    centres = []
    for e in update.entities:
        for cube in e.cubes:
            cx, cy = _xy(cube.pose.position)
            yaw = _yaw(cube.pose.orientation)  # about z, x north: on the page the heading is -yaw from north
            hl, hb = cube.size.x / 2, cube.size.y / 2
            pts = []
            for ax_, ay_ in ((hl, hb), (hl, -hb), (-hl, -hb), (-hl, hb)):  # body corners, x fwd, y port
                wx = ax_ * math.cos(yaw) - ay_ * math.sin(yaw)
                wy = ax_ * math.sin(yaw) + ay_ * math.cos(yaw)
                pts.append((cx - wy, cy + wx))
            ax.add_patch(Polygon(pts, closed=True, color=_rgba(cube.color), zorder=4))
            centres.append((cx, cy))
        for cyl in e.cylinders:
            cx, cy = _xy(cyl.pose.position)
            ax.add_patch(Circle((cx, cy), cyl.size.x / 2, color=_rgba(cyl.color), zorder=3))
            centres.append((cx, cy))
        for line in e.lines:
            xs, ys = zip(*(_xy(p) for p in line.points), strict=True) if line.points else ((), ())
            ax.plot(xs, ys, color=_rgba(line.color), lw=max(1.0, line.thickness * 0.8), zorder=2)
        for text in e.texts:
            x, y = _xy(text.pose.position)
            ax.annotate(text.text, (x, y), xytext=(6, 6), textcoords="offset points", color=_rgba(text.color),
                        fontsize=10, zorder=5)
    if centres:
        mx = sum(c[0] for c in centres) / len(centres)
        my = sum(c[1] for c in centres) / len(centres)
        half = (span or 2.2 * max(80.0, max(math.hypot(c[0] - mx, c[1] - my) for c in centres))) / 2
        ax.set_xlim(mx - half, mx + half)
        ax.set_ylim(my - half, my + half)
    ax.set_aspect("equal")
    ax.grid(True, color="#3a3f48", lw=0.5)
    ax.tick_params(colors="#aab0bb")
    ax.set_xlabel("east [m]", color="#aab0bb")
    ax.set_ylabel("north [m]", color="#aab0bb")
    ax.set_title(f"/scene at t = {t:.1f} s (foxglove.SceneUpdate, {len(update.entities)} entities)", color="#e6e8eb")
    fig.tight_layout()
    fig.savefig(out, dpi=90, facecolor=fig.get_facecolor())
    plt.close(fig)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("run_dir", type=Path)
    parser.add_argument("--at", type=float, help="simulated time in s (default: the middle of the run)")
    parser.add_argument("--out", type=Path, default=Path("docs/scene.png"))
    parser.add_argument("--span", type=float, help="metres shown across (default: what the entities need)")
    args = parser.parse_args()
    frames = scenes(args.run_dir / "recording.mcap")
    if not frames:
        print(f"no /scene frames in {args.run_dir / 'recording.mcap'}", file=sys.stderr)
        return 2
    at = args.at if args.at is not None else frames[len(frames) // 2][0]
    t, update = min(frames, key=lambda f: abs(f[0] - at))
    draw(update, t, args.out, args.span)
    print(f"{args.out}: /scene at t = {t:.1f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
