"""CPU per thread of a process, from /proc/<pid>/task/<tid>/stat (user+sys) and the threads' OS
names (/proc/<pid>/task/<tid>/comm), with the driver's threads labelled: the host's (the
master) and the emulated drive's (sim_can only; on a real bed that is the servo drive's
firmware, not the host's CPU).

    .venv/bin/python bench/thread_cpu.py PID [seconds]      # e.g. the driver node of a running bed
"""
from __future__ import annotations

import os
import sys
import time

CLOCK_TICK = os.sysconf("SC_CLK_TCK")

# OS thread names the driver gives its threads (swingboard_driver.realtime).
DRIVER_THREADS = {
    "driver-cycle": ("master cycle (1 kHz SYNC loop, BoardState publishing)", "host"),
    "driver-lockstep": ("lockstep step (master cycles + emulated drive, simulated time)", "host + drive"),
    "master-can-rx": ("master CAN receive (TPDO, EMCY, heartbeat decoding)", "host"),
    "emu-drive-rx": ("emulated drive CAN receive (its drive law + plant on SYNC)", "drive"),
    "emu-drive-sup": ("emulated drive supervision (heartbeat, deadlines)", "drive"),
}
WHOSE = {"host": "host CPU", "drive": "the drive's firmware on a real bed, not the host",
         "host + drive": "host and emulated drive in one thread", "other": "host CPU"}


POLICIES = {0: "", 1: "SCHED_FIFO", 2: "SCHED_RR"}


def thread_stats(pid: int | str = "self") -> dict:
    """{tid: (OS thread name, user + sys CPU s, scheduling policy and priority or "")} of every
    thread of ``pid``. A thread started in C++ (DDS) carries the name of the thread that started it."""
    result = {}
    task = f"/proc/{pid}/task"
    for tid in os.listdir(task):
        try:
            with open(f"{task}/{tid}/stat") as f:
                head, tail = f.read().rsplit(")", 1)
        except OSError:
            continue                                     # the thread ended meanwhile
        fields = tail.split()
        policy = POLICIES.get(int(fields[38]), f"policy {fields[38]}")
        result[int(tid)] = (head.split("(", 1)[1], (int(fields[11]) + int(fields[12])) / CLOCK_TICK,
                            f"{policy} {fields[37]}" if policy else "")
    return result


def label(comm: str) -> tuple[str, str]:
    """(what the thread is, whose CPU: "host", "drive", "host + drive" or "other")."""
    if comm in DRIVER_THREADS:
        return DRIVER_THREADS[comm]
    return f"other: {comm}", "other"


def cpu_by_thread(before: dict, after: dict, elapsed: float) -> dict:
    """{label: (% of one core, whose)} over ``elapsed`` s, threads of the same label summed."""
    shares: dict = {}
    for tid, (comm, seconds, _) in after.items():
        what, whose = label(comm)
        share = (seconds - before.get(tid, (comm, 0.0, ""))[1]) / elapsed * 100.0
        previous = shares.get(what, (0.0, whose))[0]
        shares[what] = (previous + share, whose)
    return shares


def lines(shares: dict, indent: str = "  ") -> list[str]:
    total = sum(share for share, _ in shares.values())
    drive = sum(share for share, whose in shares.values() if whose == "drive")
    mixed = sum(share for share, whose in shares.values() if whose == "host + drive")
    head = f"{indent}CPU, % of one core (user+sys per thread): process {total:.1f}"
    head += f" = host {total - drive - mixed:.1f} + emulated drive {drive:.1f}"
    if mixed:
        head += f" + host and drive in one thread {mixed:.1f}"
    out = [head]
    order = list(DRIVER_THREADS.values())
    for what, (share, whose) in sorted(shares.items(), key=lambda item: (
            (order.index(DRIVER_THREADS_BY_WHAT[item[0]]) if item[0] in DRIVER_THREADS_BY_WHAT else 99), -item[1][0])):
        if share < 0.05 and whose == "other":
            continue
        out.append(f"{indent}  {what:62s} {share:5.1f} %  ({WHOSE[whose]})")
    return out


DRIVER_THREADS_BY_WHAT = {what: (what, whose) for what, whose in DRIVER_THREADS.values()}


def main():
    pid = sys.argv[1]
    seconds = float(sys.argv[2]) if len(sys.argv) > 2 else 10.0
    before, t0 = thread_stats(pid), time.monotonic()
    time.sleep(seconds)
    after = thread_stats(pid)
    print(f"thread_cpu: pid {pid} over {time.monotonic() - t0:.1f} s, load average "
          f"{' '.join(f'{x:.2f}' for x in os.getloadavg())}")
    print("\n".join(lines(cpu_by_thread(before, after, time.monotonic() - t0))))


if __name__ == "__main__":
    main()
