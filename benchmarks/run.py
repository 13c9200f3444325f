"""`make bench`: every benchmark, each printing ratios against baselines run in-process."""

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

import bench_color
import bench_color_cli
import bench_explore
import bench_field
import bench_foundation
import bench_fusion
import bench_olp
import bench_peers_olp
import bench_rostpy
import bench_semantics
import bench_supervisor

if __name__ == "__main__":
    rc = bench_foundation.main()
    rc |= bench_color.main()
    rc |= bench_color_cli.main()
    rc |= bench_semantics.main()
    rc |= bench_olp.main()
    rc |= bench_peers_olp.main()
    rc |= bench_explore.main()
    rc |= bench_field.main()
    rc |= bench_fusion.main()
    rc |= bench_rostpy.main()
    rc |= bench_supervisor.main()
    sys.exit(rc)
