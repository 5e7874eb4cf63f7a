"""Where a compiled program's time goes, by the source that wrote each operation.

Reads a folder written by ``experiments/bench_closed_loop.py --profile DIR`` (one per
row: ``program.hlo.txt``, the optimised HLO of the timed program, and the
``jax.profiler`` trace of one call under ``plugins/profile/``), sums the time of every
executed HLO operation (GPU kernels on the device's streams; on the CPU the thunks of
XLA's executor) and attributes it through the operation's metadata:

* ``--by op``: the HLO instruction (fusion, custom call, copy, ...), with its opcode;
* ``--by scope``: JAX's name stack (``op_name``), ``jit``/``vmap``/loop bodies dropped,
  cut to ``--depth`` levels (MJX names its stages: ``step/forward/fwd_position``);
* ``--by source``: the innermost frame of the Python stack in ``cooptele/``
  (``module.py:function``, with ``--lines`` the line), the code a change would touch;
* ``--by frame``: the innermost frame of any file (MJX's functions, JAX's helpers).

Control flow (``while``, ``conditional``, ``call``) is not counted itself: its body's
operations carry the time. Prints a table (share of the profiled time, total, calls)
and with ``--json`` writes it.

Usage:
  python -m experiments.bench_closed_loop --mode mission --config configs/mission.yaml \\
      --plant realistic --batches 256 --duration 0.2 --no-baseline --profile runs/profile
  python -m experiments.profile_ops runs/profile/mission_float32_realistic_256 --by source
"""

from __future__ import annotations

import argparse
import collections
import gzip
import json
import re
import sys
from pathlib import Path

CONTROL = {"while", "conditional", "call", "tuple", "get-tuple-element", "parameter", "constant", "bitcast"}
# Name-stack levels that say how the program was traced, not what it computes.
NOISE = re.compile(r"^(jit\(.*\)|vmap\(.*\)|pjit|while|body|cond|checkpoint|remat|jvp\(.*\)|transpose\(.*\)|"
                   r"branch_\d+_fun|closed_call|core_call|custom_jvp_call|custom_vjp_call.*)$")
_INSTR = re.compile(r"^\s*(?:ROOT )?%?([\w.\-]+) = .*?\s([a-z][\w\-]*)\(")
_META = re.compile(r'metadata=\{([^}]*)\}')


def _table(text: str, name: str) -> str:
    m = re.search(rf"^{name}\n(.*?)(?=\n\n|\n[A-Z][A-Za-z]+\n|\Z)", text, re.S | re.M)
    return m.group(1) if m else ""


class Program:
    """The optimised HLO's instructions (opcode, name stack, stack frame) and its frame tables."""

    def __init__(self, text: str):
        self.ops: dict[str, tuple[str, str, int]] = {}
        for line in text.splitlines():
            m = _INSTR.match(line)
            if not m:
                continue
            meta = _META.search(line)
            op_name = frame = ""
            if meta:
                on = re.search(r'op_name="([^"]*)"', meta.group(1))
                sf = re.search(r"stack_frame_id=(\d+)", meta.group(1))
                op_name, frame = (on.group(1) if on else ""), (int(sf.group(1)) if sf else 0)
            self.ops.setdefault(m.group(1), (m.group(2), op_name, frame or 0))
        files = dict(re.findall(r'^(\d+) "(.*)"$', _table(text, "FileNames"), re.M))
        funcs = dict(re.findall(r'^(\d+) "(.*)"$', _table(text, "FunctionNames"), re.M))
        self.locations = {int(i): (files.get(f, "?"), funcs.get(g, "?"), int(line)) for i, f, g, line in re.findall(
            r"^(\d+) \{file_name_id=(\d+) function_name_id=(\d+) line=(\d+)", _table(text, "FileLocations"), re.M)}
        # A frame's parent is printed one above its id (0: none).
        self.frames = {int(i): (int(loc), int(parent) - 1) for i, loc, parent in re.findall(
            r"^(\d+) \{file_location_id=(\d+) parent_frame_id=(\d+)", _table(text, "StackFrames"), re.M)}

    def stack(self, frame: int):
        """The Python stack of a frame, innermost first: (file, function, line)."""
        seen = set()
        while frame in self.frames and frame not in seen:
            seen.add(frame)
            loc, frame = self.frames[frame]
            if loc in self.locations:
                yield self.locations[loc]

    def key(self, name: str, by: str, depth: int, lines: bool) -> str:
        opcode, op_name, frame = self.ops.get(name, ("?", "", 0))
        if by == "op":
            return f"{name} ({opcode})"
        if by == "scope":
            parts = [p for p in op_name.split("/") if p and not NOISE.match(p)]
            return "/".join(parts[:depth]) or "(none)"
        for file, func, line in self.stack(frame):
            if by == "frame" or "/cooptele/" in file:
                where = file.split("/cooptele/")[-1] if "/cooptele/" in file else Path(file).name
                return f"{where}:{func}" + (f":{line}" if lines else "")
        return "(no source)"


def events(folder: Path):
    """(HLO op, microseconds) of every executed operation in the folder's trace."""
    traces = sorted(folder.glob("plugins/profile/*/*.trace.json.gz"))
    if not traces:
        sys.exit(f"{folder}: no plugins/profile/*/*.trace.json.gz (write one with bench_closed_loop --profile)")
    trace = json.load(gzip.open(traces[-1]))["traceEvents"]
    procs = {e["pid"]: e["args"]["name"] for e in trace if e.get("ph") == "M" and e.get("name") == "process_name"}
    device = {p for p, n in procs.items() if "/device:" in n}
    for e in trace:
        if e.get("ph") != "X" or (device and e["pid"] not in device):
            continue
        op = (e.get("args") or {}).get("hlo_op")
        if op is None and device:
            op = e["name"]
        if op is not None:
            yield op, float(e.get("dur", 0.0))


def profile(folder: Path, by: str = "source", depth: int = 4, lines: bool = False):
    program = Program((folder / "program.hlo.txt").read_text())
    time, calls = collections.Counter(), collections.Counter()
    unknown = 0.0
    for op, dur in events(folder):
        if op not in program.ops:  # a GPU kernel named after its fusion, '.' written '_'
            alt = re.sub(r"_(\d+)$", r".\1", op)
            if alt in program.ops:
                op = alt
            else:
                unknown += dur
                continue
        if program.ops[op][0] in CONTROL:
            continue
        k = program.key(op, by, depth, lines)
        time[k] += dur
        calls[k] += 1
    total = sum(time.values())
    rows = [{"key": k, "share": t / total if total else 0.0, "us": t, "calls": calls[k]}
            for k, t in time.most_common()]
    return {"folder": str(folder), "by": by, "profiled_us": total, "unattributed_us": unknown, "rows": rows}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("folder", type=Path, help="a row folder written by bench_closed_loop --profile")
    ap.add_argument("--by", choices=("op", "scope", "source", "frame"), default="source")
    ap.add_argument("--depth", type=int, default=4, help="name-stack levels kept by --by scope")
    ap.add_argument("--lines", action="store_true", help="--by source/frame: one row per line, not per function")
    ap.add_argument("--top", type=int, default=25)
    ap.add_argument("--json", type=Path, default=None)
    args = ap.parse_args(argv)
    out = profile(args.folder, args.by, args.depth, args.lines)
    print(f"{args.folder}: {out['profiled_us'] / 1e3:.1f} ms of operations by {args.by}"
          + (f" ({out['unattributed_us'] / 1e3:.1f} ms not in the program)" if out["unattributed_us"] else ""))
    for r in out["rows"][: args.top]:
        print(f"{100 * r['share']:6.1f} %  {r['us'] / 1e3:9.2f} ms  {r['calls']:8d}  {r['key']}")
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(out, indent=1))


if __name__ == "__main__":
    main()
