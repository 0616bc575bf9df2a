"""Start-up time of ``oma --help`` against ``python -c "import numpy"`` (issue #12: within 3x).

Each command is run ``--runs`` times, interleaved so that a change of machine
load hits both alike, after ``--warmup`` runs of each (the page cache and
``__pycache__`` filled).  The median wall time of each and their ratio are
printed; ``--max-ratio`` makes the script exit 1 above it (for CI, if wanted).
Also prints which heavy modules ``import pipelines.cli`` loads (none, by design).

    python benchmarks/startup.py --runs 20
"""

from __future__ import annotations

import argparse
import shutil
import statistics
import subprocess
import sys
import time
from pathlib import Path

HEAVY = ("numpy", "scipy", "pandas", "matplotlib", "pyarrow", "rich", "pyuff")


def oma_command() -> list[str]:
    """The installed ``oma`` console script beside this interpreter, else an equivalent ``python -c``."""
    script = shutil.which("oma", path=str(Path(sys.executable).parent))
    if script:
        return [script, "--help"]
    return [sys.executable, "-c", "from pipelines.cli import main; main()", "--help"]


def wall_time(cmd: list[str]) -> float:
    t0 = time.perf_counter()
    subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    return time.perf_counter() - t0


def heavy_modules_of_cli() -> list[str]:
    code = ("import sys, pipelines.cli; "
            f"print(' '.join(m for m in {HEAVY!r} if m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", code], check=True, capture_output=True, text=True).stdout
    return out.split()


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=20, help="timed runs of each command")
    ap.add_argument("--warmup", type=int, default=3, help="untimed runs of each command first")
    ap.add_argument("--max-ratio", type=float, default=None, help="exit 1 if the ratio exceeds this")
    args = ap.parse_args(argv)
    numpy_cmd = [sys.executable, "-c", "import numpy"]
    oma_cmd = oma_command()
    for _ in range(args.warmup):
        wall_time(numpy_cmd)
        wall_time(oma_cmd)
    t_numpy, t_oma = [], []
    for _ in range(args.runs):
        t_numpy.append(wall_time(numpy_cmd))
        t_oma.append(wall_time(oma_cmd))
    m_numpy, m_oma = statistics.median(t_numpy), statistics.median(t_oma)
    ratio = m_oma / m_numpy
    print(f"python -c 'import numpy': median {1e3 * m_numpy:.0f} ms (min {1e3 * min(t_numpy):.0f}, "
          f"max {1e3 * max(t_numpy):.0f}) over {args.runs} runs")
    print(f"{' '.join(Path(c).name if i == 0 else c for i, c in enumerate(oma_cmd))}: median {1e3 * m_oma:.0f} ms "
          f"(min {1e3 * min(t_oma):.0f}, max {1e3 * max(t_oma):.0f})")
    print(f"ratio oma --help / import numpy: {ratio:.2f} (target <= 3)")
    heavy = heavy_modules_of_cli()
    print("heavy modules loaded by 'import pipelines.cli': " + (", ".join(heavy) if heavy else "none"))
    if args.max_ratio is not None and ratio > args.max_ratio:
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
