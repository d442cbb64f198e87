"""One Lb-KAN block of the Monte Carlo search, over the search's own horizon: its time, or its instructions.

``init-search`` scores every candidate over 60 s, and a block behaves
differently late in a run (lanes reach the ball ‖θ̂‖ = θ̄ and are redone
exactly, the lanes' knot spans spread), so a short block is not a sample of
a search.  This script runs one block of ``--candidates`` lanes over
``--horizon`` s (the search's draws of seed 10⁶, the paper scenario) and
prints the sum of its J, so that trees can be held to the same doubles:

* by default the thread's CPU time per candidate-step, median of ``--reps``;
* with ``--callgrind 1`` the instructions of the block call alone, under
  ``valgrind --tool=callgrind --instr-atstart=no`` (instrumented around the
  call by ``callgrind_control``; a native run first fills the JIT cache, so
  nothing compiles under valgrind).  Instruction counts do not depend on the
  machine's load: 32 lanes × 30 s take about 10 minutes;
* with ``--same 1`` the thread's CPU time of the block beside that of a block whose lanes are all
  the first candidate, alternated in one process: without the lanes' spread over knot spans (every
  node's rows the same for all lanes) a block does the least work it can, which bounds what grouping
  similar candidates into blocks could gain;
* with ``--all N`` the search itself on one thread: the first ``N`` candidates of that draw
  (``init-search`` takes 1000) in its blocks of ``--candidates`` lanes (56 on two workers), one
  after another through ``cosim.studies.init_search.evaluate``: the process's CPU time per
  candidate-step over all of them, median of ``--reps``.  One block is not a sample of the
  search (the draw's blocks differ by several per cent), this is;
* with ``--callgrind 1 --screen KIND`` the instructions of that network's exact block and of its
  screening block (:mod:`cosim.loop.screen_lanes`) and their ratio: the figure the machine's load does
  not move;
* with ``--screen KIND`` (``lbkan``, ``lbdnn``, ``lblstm``) the thread's CPU time of that network's
  block and of the same block through the screening loop (:mod:`cosim.loop.screen_lanes`),
  alternated ``--reps`` times in one process: both medians, their ratio, and the largest relative
  difference of the two J of a lane (a figure the machine's load hardly moves: one thread each);
* with ``--perf 1`` where the block's time goes: ``perf record -e cpu-clock``
  around a run compiled afresh (into a temporary cache, so that numba's
  library can list its functions), each sample in compiled code given to
  the numba function whose entry address precedes it, those in the C math
  library to its symbol; shares of the samples in the two (the
  interpreter's, the compiler's and the kernel's are left out).  With the environment's
  ``BENCH_SCREEN=KIND:0`` (``KIND:1``) the same for that network's exact (screening) block, as
  ``--callgrind 1`` counts it;
* with ``--perf 2`` the same samples by loop as well: the child copies out its compiled code, which
  ``objdump`` disassembles, and each sample goes to the innermost loop around it (the smallest
  range from a backward jump's target to the jump); the hottest loops with their share of the
  samples in compiled code and their instruction mix (packed ``ymm``/``zmm`` against scalar ``sd``
  arithmetic, loads, stores): whether the time is in the SIMD loops or in scalar code.

Another tree (a ``git worktree`` of an older commit, down to d0b7940, whose
search had other module names): run this file from there,
``cd /tmp/old && PYTHONPATH=/tmp/old python /path/to/benchmarks/bench_search_block.py --callgrind 1``.

Usage: ``python benchmarks/bench_search_block.py [--candidates 32] [--horizon 30] [--reps 3] [--callgrind 0] [--perf 0|1|2]``
``[--same 0] [--all 0] [--screen KIND]``
"""

from __future__ import annotations

import bisect
import collections
import json
import os
import re
import statistics
import subprocess
import sys
import tempfile
import time

SEED = 10**6


def block_call(candidates: int, horizon: float):
    """``(run, warm, thetas, block, n_steps)``: ``run(thT)`` scores the block ``thT`` (p, C), ``warm()``
    loads its compiled code; the block's ``θ̂(0)`` (C, p); the compiled block loop (numba's dispatcher);
    the steps of the horizon."""
    try:
        from cosim.config import scenario as sc
        from cosim.loop.search_lanes import block_costs, kan_block_costs
        from cosim.studies.init_search import draw_candidates, search_problem
    except ImportError:                         # the layout before the restructuring (d0b7940)
        from cosim import scenario as sc
        from cosim.init_search import _LOOP_ARGS, draw_candidates, search_problem
        from cosim.search_kernels import kan_block_costs

        scen = sc.Scenario()
        p = search_problem(scen, "lbkan", horizon, SEED)
        args = [p[k] for k in _LOOP_ARGS]
        short = [p["x0"], p["t0"], p["h"], 10] + args[4:]
        return ((lambda thT: kan_block_costs(thT, *args)), (lambda thT: kan_block_costs(thT, *short)),
                draw_candidates(scen, "lbkan", candidates, SEED), kan_block_costs, p["n_steps"])
    scen = sc.Scenario()
    kind, screened = os.environ.get("BENCH_SCREEN", "lbkan:0").split(":")     # --callgrind 1 --screen KIND
    costs, block = kan_block_costs, block_costs
    if screened == "1":
        from cosim.loop.screen_lanes import screen_block_costs as block, screen_costs_of_block as costs
    loop = search_problem(scen, kind, horizon, SEED)
    return ((lambda thT: costs(thT, loop)), (lambda thT: costs(thT, loop._replace(n_steps=10))),
            draw_candidates(scen, kind, candidates, SEED), block, loop.n_steps)


def child(candidates: int, horizon: float, mode: str) -> None:
    """``mode``: ``warm`` (load or compile only), ``count`` (under callgrind), ``perf`` (write the entry
    addresses of the block's functions to ``$BENCH_ADDRESSES``, then run), or a number of timed reps."""
    import numpy as np

    run, warm, thetas, block, n_steps = block_call(candidates, horizon)
    warm(np.ascontiguousarray(thetas.T))
    if mode == "warm":
        return
    if mode == "perf":
        lib = next(iter(block.overloads.values())).library
        names = [f.name for f in lib._final_module.functions if not f.is_declaration]
        entries = {n: lib.get_pointer_to_function(n) for n in names}
        with open(os.environ["BENCH_ADDRESSES"], "w") as f:
            json.dump(entries, f)
        print(f"J_sum {float(run(np.ascontiguousarray(thetas.T)).sum())!r}")
        if os.environ.get("BENCH_CODE"):        # --perf 2: the machine code too
            dump_code(entries, os.environ["BENCH_CODE"])
        return
    if mode == "count":
        toggle = lambda on: subprocess.run(["callgrind_control", "-i", on, str(os.getpid())], check=True,
                                           capture_output=True)
        thT = np.ascontiguousarray(thetas.T)
        toggle("on")
        J = run(thT)
        toggle("off")
        print(f"J_sum {float(J.sum())!r} steps {n_steps}")
        return
    def timed(rows):
        thT = np.ascontiguousarray(rows.T)
        start = time.thread_time()
        J = run(thT)
        return (time.thread_time() - start) / (candidates * n_steps) * 1e6, J

    if mode.startswith("screen:"):
        return screen_block(candidates, horizon, *mode.split(":")[1:])
    if mode.startswith("all:"):
        return whole_search(candidates, horizon, *map(int, mode[4:].split(":")))
    reps, same = (int(mode[5:]), True) if mode.startswith("same:") else (int(mode), False)
    us, us_same = [], []
    for _ in range(reps):
        t, J = timed(thetas)
        us.append(t)
        if same:
            us_same.append(timed(np.repeat(thetas[:1], candidates, axis=0))[0])
    tail = f" same {statistics.median(us_same)!r}" if same else ""
    print(f"J_sum {float(J.sum())!r} us {statistics.median(us)!r} min {min(us)!r}{tail}")


def whole_search(block: int, horizon: float, n: int, reps: int) -> None:
    """``--all n``: the search's ``n`` candidates in blocks of ``block`` on one thread; prints ``J_sum``, ``us``, ``min``."""
    from cosim.config import scenario as sc
    from cosim.studies.init_search import draw_candidates, evaluate, search_problem

    scen = sc.Scenario()
    loop = search_problem(scen, "lbkan", horizon, SEED)
    thetas = draw_candidates(scen, "lbkan", n, SEED)
    evaluate(loop._replace(n_steps=10), thetas[:block], workers=1, block=block)        # load the compiled code
    us = []
    for _ in range(reps):
        start = time.process_time()
        J = evaluate(loop, thetas, workers=1, block=block)
        us.append((time.process_time() - start) / (n * loop.n_steps) * 1e6)
    print(f"J_sum {float(J.sum())!r} us {statistics.median(us)!r} min {min(us)!r}")


def screen_block(candidates: int, horizon: float, reps: str, kind: str) -> None:
    """``--screen KIND``: one block exact and screened, alternated; prints ``us``, ``screen``, ``delta``."""
    import numpy as np

    from cosim.config import scenario as sc
    from cosim.loop.screen_lanes import screen_costs_of_block
    from cosim.loop.search_lanes import costs_of_block
    from cosim.studies.init_search import draw_candidates, search_problem

    scen = sc.Scenario()
    loop = search_problem(scen, kind, horizon, SEED)
    thetas = draw_candidates(scen, kind, candidates, SEED)
    times = {costs_of_block: [], screen_costs_of_block: []}
    J = {}
    for fn in times:                                    # load the compiled code
        fn(np.ascontiguousarray(thetas.T), loop._replace(n_steps=10))
    for _ in range(int(reps)):
        for fn in times:
            thT = np.ascontiguousarray(thetas.T)
            start = time.thread_time()
            J[fn] = fn(thT, loop)
            times[fn].append((time.thread_time() - start) / (candidates * loop.n_steps) * 1e6)
    e, sj = J[costs_of_block], J[screen_costs_of_block]
    ok = np.isfinite(e) & np.isfinite(sj)
    print(f"us {statistics.median(times[costs_of_block])!r} screen {statistics.median(times[screen_costs_of_block])!r} "
          f"delta {float(np.max(np.abs(sj[ok] / e[ok] - 1))) if ok.any() else 0.0!r}")


def main() -> None:
    if len(sys.argv) > 1 and sys.argv[1] == "--child":
        return child(int(sys.argv[2]), float(sys.argv[3]), sys.argv[4])
    sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
    from options import options

    args = options(__doc__, candidates=32, horizon=30.0, reps=3, callgrind=0, perf=0, same=0, all=0, screen="")
    me = [sys.executable, os.path.abspath(__file__), "--child", str(args.candidates), str(args.horizon)]
    if args.perf:
        return profile(me, args)
    if args.screen and args.callgrind:
        return count_screen(me, args)
    if args.screen:
        out = subprocess.run([*me, f"screen:{args.reps}:{args.screen}"], check=True, capture_output=True,
                             text=True).stdout.split()
        exact, screened = float(out[1]), float(out[3])
        print(f"{args.screen} block, {args.candidates} lanes x {args.horizon:g} s, one thread: exact {exact:.3f}, "
              f"screened {screened:.3f} us per candidate-step (medians of {args.reps}, alternated): ratio "
              f"{screened / exact:.3f}; largest relative difference of a lane's J {float(out[5]):.3g}")
        return
    if not args.callgrind:
        mode = f"all:{args.all}:{args.reps}" if args.all else f"same:{args.reps}" if args.same else str(args.reps)
        out = subprocess.run([*me, mode], check=True, capture_output=True, text=True).stdout.split()
        what = (f"Lb-KAN search, {args.all} candidates in blocks of {args.candidates} on one thread" if args.all
                else f"Lb-KAN block, {args.candidates} lanes")
        print(f"{what} x {args.horizon:g} s: {float(out[3]):.3f} us per "
              f"candidate-step (median of {args.reps}, min {float(out[5]):.3f}); sum of J {out[1]}")
        if args.same:
            print(f"every lane the first candidate: {float(out[7]):.3f} us per candidate-step "
                  f"(median of {args.reps}), {float(out[7]) / float(out[3]):.3f} of the block's")
        return
    n, j_sum, steps = count(me)
    print(f"Lb-KAN block, {args.candidates} lanes x {args.horizon:g} s: {n:,} instructions "
          f"({n / (args.candidates * steps):,.0f} per candidate-step); sum of J {j_sum}")


def count(me: list[str], env: dict | None = None) -> tuple[int, str, int]:
    """``(instructions, sum of J, steps)`` of the block call alone under callgrind (after a native warm run)."""
    subprocess.run([*me, "warm"], check=True, env=env)
    with tempfile.TemporaryDirectory() as tmp:
        proc = subprocess.run(["valgrind", "--tool=callgrind", "--instr-atstart=no",
                               f"--callgrind-out-file={tmp}/cg.out", *me, "count"], capture_output=True, text=True,
                              env=env)
    got = re.search(r"Collected : (\d+)", proc.stderr)
    if proc.returncode != 0 or not got:
        sys.exit(f"bench_search_block: the run under callgrind failed (exit {proc.returncode}):\n{proc.stderr[-2000:]}")
    words = proc.stdout.split()                 # J_sum <value> steps <n>
    return int(got.group(1)), words[-3], int(words[-1])


def count_screen(me: list[str], args) -> None:
    """``--callgrind 1 --screen KIND``: the instructions of KIND's exact block and of its screening block."""
    n = {}
    for screened in (0, 1):
        env = {**os.environ, "BENCH_SCREEN": f"{args.screen}:{screened}", "OPENBLAS_NUM_THREADS": "1"}
        n[screened], _, steps = count(me, env)
    per = {k: v / (args.candidates * steps) for k, v in n.items()}
    print(f"{args.screen} block, {args.candidates} lanes x {args.horizon:g} s, instructions per candidate-step: "
          f"exact {per[0]:,.0f}, screened {per[1]:,.0f}: ratio {per[1] / per[0]:.3f} (callgrind)")


def _function_name(mangled: str) -> str:
    """The last name of numba's mangled ``_ZN<len><name>…`` (``cfunc.`` and ``cpython`` wrappers included)."""
    s = mangled.removeprefix("cfunc.").removeprefix("_ZN")
    names, i = [], 0
    while i < len(s) and s[i].isdigit():
        j = i
        while s[j].isdigit():
            j += 1
        names.append(s[j:j + int(s[i:j])])
        i = j + int(s[i:j])
    return names[-1] if names else mangled[:40]


def profile(me: list[str], args) -> None:
    """``--perf 1``: the shares of the block's samples by compiled function and C math function;
    ``--perf 2`` also by loop (:func:`hot_loops`)."""
    with tempfile.TemporaryDirectory() as tmp:
        env = {**os.environ, "LBKAN_FMU_CACHE_DIR": f"{tmp}/cache", "BENCH_ADDRESSES": f"{tmp}/addresses.json"}
        if args.perf == 2:
            env["BENCH_CODE"] = f"{tmp}/code"
        subprocess.run(["perf", "record", "-q", "-e", "cpu-clock", "-F", "4000", "-o", f"{tmp}/perf.data",
                        *me, "perf"], check=True, env=env, stdout=subprocess.DEVNULL)
        samples = subprocess.run(["perf", "script", "-i", f"{tmp}/perf.data", "-F", "ip,sym,dso"], check=True,
                                 capture_output=True, text=True).stdout.splitlines()
        with open(f"{tmp}/addresses.json") as f:
            entries = sorted((a, _function_name(n)) for n, a in json.load(f).items() if a)
        loops = hot_loops(samples, f"{tmp}/code") if args.perf == 2 else []
    starts = [a for a, _ in entries]
    count = collections.Counter()
    for line in samples:
        words = line.split()
        if not words:
            continue
        if "perf-" in line:                 # numba's compiled code (perf's map of anonymous code)
            i = bisect.bisect_right(starts, int(words[0], 16)) - 1
            count[entries[i][1] if i >= 0 else "?"] += 1
        elif "libm" in line and len(words) > 2:
            count["C math library: " + words[1]] += 1
    total = sum(count.values())
    print(f"Lb-KAN block, {args.candidates} lanes x {args.horizon:g} s: {total} samples in compiled code and "
          f"the C math library")
    for name, n in count.most_common():
        print(f"  {100 * n / total:5.1f} %  {name}")
    for line in loops:
        print(line)


def dump_code(entries: dict, folder: str) -> None:
    """``folder/code.json``: each compiled function's entry and the file of its bytes up to the next
    entry (the child of ``--perf 2``; read from the process's own memory, as loaded)."""
    import ctypes

    os.makedirs(folder, exist_ok=True)
    ranked = sorted((a, n) for n, a in entries.items() if a)
    rows = []
    for i, (a, n) in enumerate(ranked):
        size = min(ranked[i + 1][0] - a if i + 1 < len(ranked) else 65536, 1 << 20)
        path = f"{folder}/f{i}.bin"
        with open(path, "wb") as f:
            f.write(ctypes.string_at(a, size))
        rows.append((n, a, size, path))
    with open(f"{folder}/code.json", "w") as f:
        json.dump(rows, f)


#: ``--perf 2``: how an instruction of a loop is counted in its mix (AT&T syntax, objdump's).
_MIX = {"packed": re.compile(r"^v\w+pd\s.*%[yz]mm"), "scalar": re.compile(r"^v(add|sub|mul|div|f\w*madd\w*)sd\s"),
        "loads": re.compile(r"^v?mov\w*\s+[-\w]*\(.*,\s*%"), "stores": re.compile(r"^v?mov\w*\s+%\w+,\s*[-\w]*\(")}


def hot_loops(samples: list[str], folder: str, top: int = 10) -> list[str]:
    """The lines of ``--perf 2``: the ``top`` innermost loops of the compiled code by their samples.

    A loop is the range from a backward jump's target to the jump; a sample goes to the smallest
    range around it (the instruction itself where none is)."""
    with open(f"{folder}/code.json") as f:
        code = json.load(f)
    starts = [a for _, a, _, _ in code]
    hits = collections.Counter()
    for line in samples:
        if "perf-" in line:
            ip = int(line.split()[0], 16)
            i = bisect.bisect_right(starts, ip) - 1
            if i >= 0 and ip < code[i][1] + code[i][2]:
                hits[(i, ip - code[i][1])] += 1
    total = sum(hits.values())
    loops, shapes = collections.Counter(), {}
    for i in sorted({i for i, _ in hits}):
        name, _, _, path = code[i]
        text = subprocess.run(["objdump", "-D", "-b", "binary", "-mi386:x86-64", "--no-show-raw-insn", path],
                              capture_output=True, text=True, check=True).stdout
        ins = [(int(m.group(1), 16), m.group(2).strip()) for m in re.finditer(r"^\s*([0-9a-f]+):\s+(.*)$", text, re.M)]
        offsets = [o for o, _ in ins]
        back = [(int(m.group(1), 16), o) for o, t in ins
                if (m := re.match(r"j\w+\s+0x([0-9a-f]+)$", t)) and int(m.group(1), 16) <= o]
        for (j, off), n in hits.items():
            if j != i:
                continue
            inside = [(b - a, a, b) for a, b in back if a <= off <= b]
            a, b = min(inside)[1:] if inside else (off, off)
            loops[(i, a, b)] += n
            if (i, a, b) not in shapes:
                body = [t for _, t in ins[bisect.bisect_left(offsets, a):bisect.bisect_right(offsets, b)]]
                shapes[(i, a, b)] = (_function_name(name), len(body),
                                     {k: sum(bool(r.match(t)) for t in body) for k, r in _MIX.items()})
    out = [f"the {top} hottest loops of the compiled code ({total} samples): share, function, offsets, size, mix"]
    for key, n in loops.most_common(top):
        fn, size, mix = shapes[key]
        out.append(f"  {100 * n / total:5.1f} %  {fn} +{key[1]:x}..{key[2]:x}: {size} instructions, "
                   + ", ".join(f"{v} {k}" for k, v in mix.items()))
    return out


if __name__ == "__main__":
    main()
