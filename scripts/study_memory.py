"""Wall time and memory of a robustness study: the command, and every process it starts, sampled.

Runs ``thermo-casadi robustness ARGS...`` as a child process and, every
``--every`` seconds, reads the resident set size of the child and of all its
descendants (a LocalCluster's nannies and workers) from ``/proc``. Prints the
wall time, the client's peak RSS, the peak of the sum over the process tree,
the size of ``samples.jsonl`` and the chips and per-chip cost from the run's
``robustness.json``; ``--samples-log F`` also writes every sample as CSV.
This is what docs/robustness.md's "A million chips" table comes from::

    python scripts/study_memory.py -- --spread configs/robustness/paper_batch.yaml \\
        --samples 1000000 --seed 1 --workers 2 --no-plots --out out/robustness/1e6

Linux only (``/proc``).
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

PAGE = os.sysconf("SC_PAGE_SIZE")


def _parents() -> dict[int, int]:
    """pid -> parent pid of every process now."""
    out = {}
    for entry in os.listdir("/proc"):
        if not entry.isdigit():
            continue
        try:
            with open(f"/proc/{entry}/stat", encoding="ascii", errors="replace") as fh:
                fields = fh.read().rsplit(")", 1)[1].split()
        except OSError:
            continue  # gone meanwhile
        out[int(entry)] = int(fields[1])
    return out


def _rss(pid: int) -> int:
    """Resident bytes of ``pid`` (0 if it is gone)."""
    try:
        with open(f"/proc/{pid}/statm", encoding="ascii") as fh:
            return int(fh.read().split()[1]) * PAGE
    except OSError:
        return 0


def tree_rss(root: int) -> tuple[int, int, int]:
    """``(root's RSS, sum over root and its descendants, processes)`` in bytes."""
    parents = _parents()
    tree, frontier = {root}, [root]
    while frontier:
        pid = frontier.pop()
        kids = [c for c, p in parents.items() if p == pid and c not in tree]
        tree.update(kids)
        frontier.extend(kids)
    sizes = {pid: _rss(pid) for pid in tree}
    return sizes[root], sum(sizes.values()), len(tree)


def _out_dir(args: list[str]) -> Path | None:
    for i, a in enumerate(args):
        if a == "--out" and i + 1 < len(args):
            return Path(args[i + 1])
        if a.startswith("--out="):
            return Path(a.split("=", 1)[1])
    return None


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--every", type=float, default=1.0, help="seconds between samples (1)")
    parser.add_argument("--samples-log", type=Path, help="write every sample here as CSV")
    parser.add_argument("study", nargs=argparse.REMAINDER, help="-- then the robustness command's arguments")
    args = parser.parse_args()
    study = args.study[1:] if args.study[:1] == ["--"] else args.study
    exe = shutil.which("thermo-casadi")
    launcher = [exe] if exe else [sys.executable, "-m", "thermo_casadi"]
    command = [*launcher, "robustness", *study]
    print("command:", " ".join(["thermo-casadi", "robustness", *study]))
    print(f"machine: {os.cpu_count()} cores, load {os.getloadavg()[0]:.1f} at the start")
    log = args.samples_log.open("w", encoding="utf-8") if args.samples_log else None
    if log:
        log.write("t_s,client_rss_mib,tree_rss_mib,processes\n")
    t0 = time.perf_counter()
    child = subprocess.Popen(command)
    peak_client = peak_tree = 0
    while child.poll() is None:
        client, tree, count = tree_rss(child.pid)
        peak_client, peak_tree = max(peak_client, client), max(peak_tree, tree)
        if log:
            log.write(f"{time.perf_counter() - t0:.1f},{client / 2**20:.1f},{tree / 2**20:.1f},{count}\n")
            log.flush()
        time.sleep(args.every)
    wall = time.perf_counter() - t0
    if log:
        log.close()
    end_load = os.getloadavg()[0]
    print(f"exit {child.returncode}; wall {wall:.0f} s ({wall / 60:.1f} min); load {end_load:.1f} at the end")
    print(f"peak RSS: client {peak_client / 2**20:.0f} MiB, client + workers {peak_tree / 2**20:.0f} MiB")
    out = _out_dir(study)
    if out is not None and (out / "robustness.json").is_file():
        result = json.loads((out / "robustness.json").read_text(encoding="utf-8"))
        ex = result.get("execution", {})
        samples = out / result.get("samples_file", "samples.jsonl")
        size = samples.stat().st_size if samples.is_file() else 0
        per_chip = ex.get("per_chip_s") or 0.0
        print(
            f"chips run {result.get('samples_run')} of {result.get('samples_requested')}, "
            f"in spec {result.get('in_spec')}; {ex.get('workers')} workers, {ex.get('chunks')} chunks, "
            f"{1e3 * per_chip:.2f} ms a chip on a worker; samples.jsonl {size / 1e6:.0f} MB"
        )
    sys.exit(child.returncode)


if __name__ == "__main__":
    main()
