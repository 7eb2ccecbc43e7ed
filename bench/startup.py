"""Start-up: time to the first drawn window, time to a one-line CLI error, peak memory.

::

    python -m bench.startup [--persons 1] [--n 3] [--no-cold]

Each figure is a fresh ``python main.py`` process, timed from its start:

* ``first_frame_s``: ``main.py --screenshot FILE.png``; the window saves the screenshot
  right after the viewport's first frame is drawn (``frameSwapped``), so the file's
  modification time marks the first frame. ``exit_s`` adds saving and quitting.
* ``cli_error_s``: ``main.py --persons 4`` and ``main.py sample --seed -1`` (both must
  print one line and exit with status 2).
* ``peak_rss_mb``: the screenshot process's peak resident memory; ``cpu_s`` its processor
  time to exit (user + system, every thread), which other processes disturb less.

*Cold* runs first evict the project's and the virtual environment's files from the page
cache (``posix_fadvise(DONTNEED)``, no root needed; pages that a running process maps stay),
as after a reboot; compiled bytecode is kept. *Warm* runs repeat with everything cached;
the median of ``--n`` is reported. Without a display the bench re-runs itself under
``xvfb-run`` (one X server for every run). The last line of stdout is one JSON object;
``load_average`` says how busy the machine was (other processes slow every figure).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
MAIN = ROOT / "main.py"
CACHED_SUFFIXES = (".py", ".pyc", ".so", ".json", ".safetensors", ".ttf", ".pyi")
CLI_ERRORS = {
    "persons": ["--persons", "4"],
    "seed": ["sample", "--seed", "-1", "--action", "walk", "--out", "x.npz"],
}


def machine() -> dict:
    """The CPU (from lscpu), its cores, AMX, and how OpenGL is provided."""
    info = {"python": platform.python_version(), "cores": os.cpu_count()}
    try:
        text = subprocess.run(["lscpu"], capture_output=True, text=True, check=True).stdout
        fields = dict(line.split(":", 1) for line in text.splitlines() if ":" in line)
        info["cpu"] = fields.get("Model name", "").strip()
        info["amx"] = "amx_tile" in fields.get("Flags", "")
        info["hypervisor"] = fields.get("Hypervisor vendor", "").strip() or None
    except (OSError, subprocess.CalledProcessError):
        info["cpu"] = platform.processor()
    info["display"] = "Xvfb (software OpenGL)" if os.environ.get("BENCH_XVFB") else "given"
    return info


def evict_page_cache(folders: list[Path]) -> int:
    """Drop the cached pages of the files under ``folders``; returns how many files."""
    count = 0
    for folder in folders:
        for dirpath, _, names in os.walk(folder):
            for name in names:
                if not name.endswith(CACHED_SUFFIXES):
                    continue
                try:
                    fd = os.open(os.path.join(dirpath, name), os.O_RDONLY)
                except OSError:
                    continue
                try:
                    os.posix_fadvise(fd, 0, 0, os.POSIX_FADV_DONTNEED)
                    count += 1
                finally:
                    os.close(fd)
    return count


def _cache_folders() -> list[Path]:
    folders = [ROOT / name for name in ("app", "cli", "core", "viewers", "resources")]
    folders.append(Path(sys.prefix))
    return [f for f in folders if f.is_dir()]


def _run(args: list[str], cwd: Path) -> tuple[float, int, str, object]:
    """``(start time, exit status, stderr, resource usage)`` of ``python main.py args``."""
    with tempfile.TemporaryFile("w+") as err:
        start = time.time()
        process = subprocess.Popen([sys.executable, str(MAIN), *args], cwd=cwd,
                                   stdout=subprocess.DEVNULL, stderr=err, text=True)  # fmt: skip
        _, status, usage = os.wait4(process.pid, 0)
        process.returncode = os.waitstatus_to_exitcode(status)
        err.seek(0)
        return start, process.returncode, err.read(), usage


def first_frame(persons: int, cold: bool, folder: Path) -> dict:
    if cold:
        evict_page_cache(_cache_folders())
    shot = folder / "first.png"
    shot.unlink(missing_ok=True)
    start, code, stderr, usage = _run(
        ["--persons", str(persons), "--screenshot", str(shot)], folder
    )
    end = time.time()
    if code != 0 or not shot.exists():
        raise SystemExit(f"screenshot run failed ({code}): {stderr[-500:]}")
    return {
        "first_frame_s": round(shot.stat().st_mtime - start, 2),
        "exit_s": round(end - start, 2),
        "cpu_s": round(usage.ru_utime + usage.ru_stime, 2),  # to exit, all threads
        "peak_rss_mb": round(usage.ru_maxrss / 1024),
    }


def cli_error(args: list[str], cold: bool, folder: Path) -> float:
    if cold:
        evict_page_cache(_cache_folders())
    start, code, stderr, _ = _run(args, folder)
    elapsed = time.time() - start
    if code != 2 or len(stderr.strip().splitlines()) != 1:
        raise SystemExit(f"main.py {' '.join(args)}: expected one line and status 2, got "
                         f"{code}: {stderr[-500:]}")  # fmt: skip
    return round(elapsed, 2)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--persons", type=int, default=1, help="the default model shown")
    parser.add_argument("--n", type=int, default=3, help="warm runs per figure (median)")
    parser.add_argument("--no-cold", action="store_true", help="warm runs only")
    args = parser.parse_args()
    if not os.environ.get("DISPLAY") and shutil.which("xvfb-run"):
        env = dict(os.environ, BENCH_XVFB="1")
        command = ["xvfb-run", "-a", sys.executable, "-m", "bench.startup", *sys.argv[1:]]
        return subprocess.run(command, cwd=ROOT, env=env).returncode

    report: dict = {"machine": machine(), "load_average": [round(v, 2) for v in os.getloadavg()]}
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        if not args.no_cold:
            report["cold"] = first_frame(args.persons, True, folder)
            report["cold"]["cli_error_s"] = {
                name: cli_error(cli, True, folder) for name, cli in CLI_ERRORS.items()
            }
        first_frame(args.persons, False, folder)  # warm the caches
        runs = [first_frame(args.persons, False, folder) for _ in range(args.n)]
        report["warm"] = {
            key: statistics.median(run[key] for run in runs)
            for key in ("first_frame_s", "exit_s", "cpu_s")
        }
        report["warm"]["peak_rss_mb"] = max(run["peak_rss_mb"] for run in runs)
        report["warm"]["cli_error_s"] = {
            name: statistics.median(cli_error(cli, False, folder) for _ in range(args.n))
            for name, cli in CLI_ERRORS.items()
        }
    report["persons"] = args.persons
    report["load_average_after"] = [round(v, 2) for v in os.getloadavg()]
    print(json.dumps(report))
    return 0


if __name__ == "__main__":
    sys.exit(main())
