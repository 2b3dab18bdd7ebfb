"""Example: a Meshcat replay page from a run file, or from a synthetic run.

    python viz/replay_demo.py                      # synthetic run -> replay_demo.html
    python viz/replay_demo.py runs/run1.npz        # a saved run  -> replay_demo.html
    python viz/replay_demo.py runs/run1.npz --serve   # live server instead (Ctrl-C stops)
"""

from __future__ import annotations

import argparse
import time

from t2biped.viz import export_html, replay
from t2biped.viz.demo import demo_record


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("run_file", nargs="?", help="run file (.npz); default: a synthetic run")
    parser.add_argument("--out", default="replay_demo.html")
    parser.add_argument("--speed", type=float, default=1.0)
    parser.add_argument("--serve", action="store_true", help="serve instead of writing a page")
    args = parser.parse_args()
    # The synthetic estimate leans 0.2 rad too far at the stance ankle and drifts.
    record = args.run_file or demo_record(estimate_offset=[0.2, 0, 0, 0, 0, 0], drift=0.01)
    if not args.serve:
        print(f"wrote {export_html(record, args.out, speed=args.speed)}")
        return
    vis = replay(record, speed=args.speed)
    print(f"open {vis.url()} (Ctrl-C stops)")
    try:
        while True:
            time.sleep(1)
    except KeyboardInterrupt:
        pass
    finally:
        vis.close()


if __name__ == "__main__":
    main()
