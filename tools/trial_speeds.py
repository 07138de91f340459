#!/usr/bin/env python3
"""Walking speed of every trial of a survey building written by `magcli synth` (MagPIE layout),
from its ground truth: the median speed over the GT samples moving faster than 0.3 m/s.

    magcli synth --preset sim-csl-paths --out /tmp/cslp
    python3 tools/trial_speeds.py /tmp/cslp/sim-csl-paths/handheld 19 [p02-rev-t6,...]

The second argument is the trials per path and direction (README: 19 for sim-csl-paths);
trial N of the folder is walk N of the survey plan (order path, trial, direction), so
N = (path * per_direction + trial) * 2 + reverse. Trials named in the optional third argument
are marked TEST. Standard library only."""
import math
import pathlib
import statistics
import sys


def speed(gt: pathlib.Path) -> tuple[float, float, float]:
    rows = [list(map(float, line.split())) for line in gt.open() if line.strip()]
    moving, length = [], 0.0
    for a, b in zip(rows, rows[1:]):
        d = math.hypot(b[1] - a[1], b[2] - a[2])
        length += d
        if b[0] > a[0] and d / (b[0] - a[0]) > 0.3:
            moving.append(d / (b[0] - a[0]))
    return statistics.median(moving), rows[-1][0] - rows[0][0], length


def main() -> None:
    folder, per_direction = pathlib.Path(sys.argv[1]), int(sys.argv[2])
    marked = set(sys.argv[3].split(",")) if len(sys.argv) > 3 else set()
    rows = []
    for gt in folder.glob("Output_gt*.txt"):
        n = int(gt.stem.removeprefix("Output_gt"))
        path, rest = divmod(n, 2 * per_direction)
        trial, reverse = divmod(rest, 2)
        name = f"p{path:02d}-{'rev' if reverse else 'fwd'}-t{trial}"
        rows.append((name, *speed(gt)))
    for name, v, secs, metres in sorted(rows, key=lambda r: r[1]):
        mark = "TEST" if name in marked else "    "
        print(f"{mark} {name}  {v:.2f} m/s  {secs:.0f} s  {metres:.1f} m")
    speeds = sorted(r[1] for r in rows)
    print(f"{len(rows)} trials: {speeds[0]:.2f}-{speeds[-1]:.2f} m/s, "
          f"median {statistics.median(speeds):.2f}")


if __name__ == "__main__":
    main()
