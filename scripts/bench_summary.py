#!/usr/bin/env python3
"""Helpers for scripts/bench-latency and scripts/bench-scaling (standard library only).

  bench_summary.py parse SUMMARY.txt   -> one line of key=value pairs from a `swarm run` summary
  bench_summary.py machine             -> the machine section of a results README (markdown)
"""
import re
import subprocess
import sys

PCT = r"p50 ([0-9.]+) us, p90 ([0-9.]+) us, p99 ([0-9.]+) us, max ([0-9.]+) us"


def parse(text):
    out = {}
    m = re.search(r"throughput: ([0-9.e+\-]+)", text)
    out["updates_per_s"] = m.group(1) if m else "nan"
    m = re.search(r"wall time:\s+([0-9.]+) s", text)
    out["wall_s"] = m.group(1) if m else "nan"
    m = re.search(r"agents:\s+(\d+|none)", text)  # "none (single-process engine)" for inline
    out["agents_used"] = ("1" if m.group(1) == "none" else m.group(1)) if m else "nan"
    for key, label in (("lat", "step latency"), ("int", "step interval")):
        m = re.search(label + r"\s+" + PCT, text)
        for k, v in zip(("p50", "p90", "p99", "max"), m.groups() if m else ["nan"] * 4):
            out[f"{key}_{k}_us"] = v
    m = re.search(r"back-pressure ([0-9.]+) ms", text)
    out["backpressure_ms"] = m.group(1) if m else "nan"
    return out


def sh(cmd):
    try:
        return subprocess.run(cmd, shell=True, capture_output=True, text=True, timeout=20).stdout.rstrip()
    except Exception as e:  # noqa: BLE001
        return f"({cmd}: {e})"


def machine():
    return "\n".join([
        "## Machine", "", "```",
        "$ lscpu | head -20", sh("lscpu | head -20"),
        "$ nproc", sh("nproc"),
        "$ free -g", sh("free -g"),
        "$ rustc --version", sh("rustc --version"),
        "$ date -u", sh("date -u"),
        "$ uptime", sh("uptime"),
        "```",
    ])


if __name__ == "__main__":
    if sys.argv[1] == "parse":
        print(" ".join(f"{k}={v}" for k, v in parse(open(sys.argv[2]).read()).items()))
    elif sys.argv[1] == "machine":
        print(machine())
