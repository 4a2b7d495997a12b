#!/usr/bin/env python3
"""Python peers of `cargo bench -p fgmpc --bench qp_solvers`: DAQP, PIQP (dense) and ProxQP
(dense) on the bench's QPs, each timed by the solver's own internal clock.

    qp_peers.py JOBS.json OUT.json    the bench's protocol (below)
    qp_peers.py qp.json               one QP as written by `./fgmpc export-qp quadrotor -o qp.json`:
                                      every peer cold at its default tolerances, a short table

JOBS.json: {"H": n×n, "lb": n, "ub": n, "sequences": {name: [f, …]}, "jobs": [job, …]} with
job = {"solver": "daqp"|"daqp_c"|"piqp"|"proxqp", "eps": tolerance, "sequence": name,
       "mode": "cold"|"warm", "passes": P} ("daqp_c": DAQP's C library in-process through
benches/daqp_harness.c, set up as "daqp", each warm sample timed around its update and solve
together; its result also has "own_solve_us", DAQP's own clock, and "clock_us").
  cold: every QP of the sequence set up from scratch and solved (P times each).
  warm: P passes along the sequence; a pass sets the solver up on QP 0 (cold), then for each
        next QP updates the linear term only and solves again, warm-started through the
        solver's own API where it has one:
          daqp    Model.update(f=…): the working set of the previous solve is kept
          proxqp  update(g=…) + InitialGuess.WARM_START_WITH_PREVIOUS_RESULT
          piqp    update(c=…); PIQP's API has no warm start (interior point): each solve
                  starts from its own initial point, only the setup is reused.
  With "kind": "general" (the bench's constrained section) the spec carries the slack
  formulation instead, {"P", "C", "native": {"H", "A", "hard", "penalty"}, "sequences": {name:
  [{"q", "xl", "xu", "l", "u", "f", "lo", "hi"}, …]}} (see run_general_job), and the solvers are
  "daqp" (slack form, eps_prox), "daqp_soft" (DAQP's own soft rows), "daqp_soft_c" (the same
  through DAQP's C library in-process, benches/daqp_harness.c: each warm sample timed around
  the update and the solve together, DAQP's own clock as own_solve_us), "piqp", "proxqp".
OUT.json: {"versions": {…}, "results": [{…job, "z": [z per QP, last pass], "solve_us": [[per QP]
per pass], "setup_us": [per setup], "iterations": [per QP, last pass], "ok": [status per QP]}]}
(daqp_soft_c also "own_solve_us", like solve_us, and "clock_us", the clock pair subtracted).
The referee (cost gap, box feasibility) is the Rust bench's, on the returned z; the times are
the solvers' own: DAQP info["solve_time"] (s), PIQP info.solve_time (s), ProxQP
info.solve_time (µs); setup times likewise (DAQP Model.setup's, PIQP's and ProxQP's setup_time).
"""

import json
import sys
from importlib.metadata import version

import numpy as np


def versions():
    return {p: version(p) for p in ("daqp", "piqp", "proxsuite", "numpy")}


class Daqp:
    def __init__(self, H, lb, ub, eps):
        import daqp

        self.daqp, self.H, self.lb, self.ub = daqp, H, lb, ub
        self.A = np.zeros((0, H.shape[0]))
        self.eps = eps
        self.model = None

    def setup(self, f):
        self.model = self.daqp.Model()
        # Settings before setup: DAQP's setup already uses them.
        self.model.settings = {"primal_tol": self.eps, "dual_tol": self.eps}
        flag, setup_s = self.model.setup(self.H, f, self.A, self.ub, self.lb)
        if flag < 0:
            raise RuntimeError(f"daqp setup failed: {flag}")
        return setup_s * 1e6

    def update(self, f):
        self.model.update(f=f)

    def solve(self):
        x, _, flag, info = self.model.solve()
        return np.array(x), info["solve_time"] * 1e6, int(info["iterations"]), flag > 0


class Piqp:
    def __init__(self, H, lb, ub, eps):
        import piqp

        self.piqp, self.H, self.lb, self.ub, self.eps = piqp, np.asfortranarray(H), lb, ub, eps

    def setup(self, f):
        s = self.piqp.DenseSolver()
        s.settings.compute_timings = True
        s.settings.eps_abs = self.eps
        s.settings.eps_rel = self.eps
        s.settings.eps_duality_gap_abs = self.eps
        s.settings.eps_duality_gap_rel = self.eps
        s.setup(self.H, f, x_l=self.lb, x_u=self.ub)
        self.solver = s
        return s.result.info.setup_time * 1e6

    def update(self, f):
        self.solver.update(c=f)

    def solve(self):
        status = self.solver.solve()
        r = self.solver.result
        ok = status == self.piqp.PIQP_SOLVED
        return np.array(r.x), r.info.solve_time * 1e6, int(r.info.iter), ok


class ProxQp:
    def __init__(self, H, lb, ub, eps):
        from proxsuite import proxqp

        self.proxqp, self.H, self.lb, self.ub, self.eps = proxqp, H, lb, ub, eps

    def setup(self, f):
        n = self.H.shape[0]
        qp = self.proxqp.dense.QP(n, 0, 0, True)
        qp.settings.compute_timings = True
        qp.settings.eps_abs = self.eps
        qp.settings.eps_rel = 0.0
        qp.settings.verbose = False
        qp.init(self.H, f, None, None, None, None, None, self.lb, self.ub)
        self.qp = qp
        return qp.results.info.setup_time

    def update(self, f):
        self.qp.settings.initial_guess = self.proxqp.InitialGuess.WARM_START_WITH_PREVIOUS_RESULT
        self.qp.update(g=f)

    def solve(self):
        self.qp.solve()
        i = self.qp.results.info
        ok = i.status == self.proxqp.QPSolverOutput.PROXQP_SOLVED
        # ProxQP reports µs.
        return np.array(self.qp.results.x), i.solve_time, int(i.iter), ok


SOLVERS = {"daqp": Daqp, "piqp": Piqp, "proxqp": ProxQp}


# ---------------------------------------------------------------------------------------------
# General rows: the constrained quadrotor QP of the bench's constrained section, in the slack
# formulation every solver gets (x = (U, s), n + soft variables):
#     min ½ xᵀPx + qᵀx   s.t.  xl ≤ x ≤ xu,  l ≤ C x ≤ u
# P = blkdiag(H, 0) (only positive semidefinite), q = (f, ρ), xl/xu the input box of U and
# s ≥ 0, C the rate rows [D 0] and each soft row twice, a U − s ≤ hi and a U + s ≥ lo.
# JSON has no infinity: a null bound is −∞ on a lower side and +∞ on an upper side.
# "daqp_soft" gets the same QP in U alone with DAQP's own soft constraints instead (below).


def _lower(v):
    return np.array([-np.inf if x is None else x for x in v], dtype=float)


def _upper(v):
    return np.array([np.inf if x is None else x for x in v], dtype=float)


def _data(qp):
    return (np.asarray(qp["q"], dtype=float), _lower(qp["xl"]), _upper(qp["xu"]),
            _lower(qp["l"]), _upper(qp["u"]))


class DaqpSlack:
    """DAQP on the slack formulation. Its Hessian is singular in s: DAQP's documented remedy is
    proximal-point iterations, `eps_prox` (negative = automatic for singular problems, the
    default -1e-6, used here; "nodes" counts the outer iterations). Warm start: Model.update
    keeps the previous solve's working set."""

    def __init__(self, spec, eps):
        import daqp

        self.daqp, self.eps = daqp, eps
        self.P = np.array(spec["P"], dtype=float)
        self.C = np.array(spec["C"], dtype=float)

    def setup(self, qp):
        q, xl, xu, l, u = _data(qp)
        self.model = self.daqp.Model()
        self.model.settings = {"primal_tol": self.eps, "dual_tol": self.eps}
        flag, setup_s = self.model.setup(
            self.P, q, self.C, np.concatenate([xu, u]), np.concatenate([xl, l])
        )
        if flag < 0:
            raise RuntimeError(f"daqp setup failed: {flag}")
        return setup_s * 1e6

    def update(self, qp):
        q, xl, xu, l, u = _data(qp)
        self.model.update(f=q, bupper=np.concatenate([xu, u]), blower=np.concatenate([xl, l]))

    def solve(self):
        x, _, flag, info = self.model.solve()
        return np.array(x), info["solve_time"] * 1e6, int(info["iterations"]), flag > 0


class DaqpSoft:
    """DAQP's own soft constraints (sense bit 8) on the QP in U: it minimises
    ½UᵀHU + fᵀU + Σ (w s + s²/(2ρ_q)) per side (docs/soft.md of DAQP). With w = ρ (the
    exact ℓ1 weight, per row in the original scale through Model.soft_weights) and
    ρ_q = 1e8 the extra quadratic term is at most s²/2e8 ≈ 1e-11 here: the same optimum to
    far below the referee's 1e-6, though not the identical formulation."""

    RHO_Q = 1e8

    def __init__(self, spec, eps):
        import daqp

        self.daqp, self.eps = daqp, eps
        nat = spec["native"]
        self.H = np.array(nat["H"], dtype=float)
        self.A = np.array(nat["A"], dtype=float)
        self.n = self.H.shape[0]
        self.hard = int(nat["hard"])
        self.penalty = np.array(nat["penalty"], dtype=float)

    def _bounds(self, qp):
        return _upper(qp["hi"]), _lower(qp["lo"])

    def setup(self, qp):
        f = np.asarray(qp["f"], dtype=float)
        hi, lo = self._bounds(qp)
        # The first n rows (the input box, identity rows) as simple bounds, the rest general.
        m = len(hi)
        sense = np.zeros(m, dtype=np.intc)
        sense[self.hard:] = 8
        self.model = self.daqp.Model()
        self.model.settings = {"primal_tol": self.eps, "dual_tol": self.eps}
        flag, setup_s = self.model.setup(self.H, f, self.A[self.n:], hi, lo, sense)
        if flag < 0:
            raise RuntimeError(f"daqp setup failed: {flag}")
        rho = np.zeros(m)
        w = np.zeros(m)
        rho[self.hard:] = self.RHO_Q
        w[self.hard:] = self.penalty
        self.model.soft_weights(rho_l=rho, rho_u=rho, w_l=w, w_u=w)
        return setup_s * 1e6

    def update(self, qp):
        f = np.asarray(qp["f"], dtype=float)
        hi, lo = self._bounds(qp)
        self.model.update(f=f, bupper=hi, blower=lo)

    def solve(self):
        x, _, flag, info = self.model.solve()
        return np.array(x), info["solve_time"] * 1e6, int(info["iterations"]), flag > 0


class PiqpSlack:
    """PIQP dense on the slack formulation (a proximal interior-point method: a semidefinite P
    needs nothing extra). No warm start in its API: the setup is reused, each solve starts from
    its own initial point."""

    def __init__(self, spec, eps):
        import piqp

        self.piqp, self.eps = piqp, eps
        self.P = np.asfortranarray(np.array(spec["P"], dtype=float))
        self.C = np.asfortranarray(np.array(spec["C"], dtype=float))

    def setup(self, qp):
        q, xl, xu, l, u = _data(qp)
        s = self.piqp.DenseSolver()
        s.settings.compute_timings = True
        s.settings.eps_abs = self.eps
        s.settings.eps_rel = self.eps
        s.settings.eps_duality_gap_abs = self.eps
        s.settings.eps_duality_gap_rel = self.eps
        s.setup(self.P, q, G=self.C, h_l=l, h_u=u, x_l=xl, x_u=xu)
        self.solver = s
        return s.result.info.setup_time * 1e6

    def update(self, qp):
        q, xl, xu, l, u = _data(qp)
        self.solver.update(c=q, h_l=l, h_u=u, x_l=xl, x_u=xu)

    def solve(self):
        status = self.solver.solve()
        r = self.solver.result
        ok = status == self.piqp.PIQP_SOLVED
        return np.array(r.x), r.info.solve_time * 1e6, int(r.info.iter), ok


class ProxQpSlack:
    """ProxQP dense on the slack formulation (proximal augmented Lagrangian: a semidefinite H is
    within its scope), box constraints on x; warm start: the previous result."""

    def __init__(self, spec, eps):
        from proxsuite import proxqp

        self.proxqp, self.eps = proxqp, eps
        self.P = np.array(spec["P"], dtype=float)
        self.C = np.array(spec["C"], dtype=float)

    def setup(self, qp):
        q, xl, xu, l, u = _data(qp)
        nv, mc = self.P.shape[0], self.C.shape[0]
        qp_ = self.proxqp.dense.QP(nv, 0, mc, True)
        qp_.settings.compute_timings = True
        qp_.settings.eps_abs = self.eps
        qp_.settings.eps_rel = 0.0
        qp_.settings.verbose = False
        qp_.init(self.P, q, None, None, self.C, l, u, xl, xu)
        self.qp = qp_
        return qp_.results.info.setup_time

    def update(self, qp):
        q, xl, xu, l, u = _data(qp)
        self.qp.settings.initial_guess = self.proxqp.InitialGuess.WARM_START_WITH_PREVIOUS_RESULT
        self.qp.update(g=q, l=l, u=u, l_box=xl, u_box=xu)

    def solve(self):
        self.qp.solve()
        i = self.qp.results.info
        ok = i.status == self.proxqp.QPSolverOutput.PROXQP_SOLVED
        return np.array(self.qp.results.x), i.solve_time, int(i.iter), ok


def daqp_harness():
    """The C harness (benches/daqp_harness.c) built against the C sources of the installed DAQP
    version: its sdist from PyPI (checked against the index's SHA-256), cached in
    target/peers/, compiled with `cc` and the flags of the sdist's own setup.py, so the library
    is the one the Python wheel wraps, built the same way."""
    import hashlib
    import io
    import re
    import subprocess
    import tarfile
    import urllib.parse
    import urllib.request
    from pathlib import Path

    ver = version("daqp")
    here = Path(__file__).resolve().parent
    cache = here.parent.parent / "target" / "peers" / f"daqp-{ver}"
    exe = cache / "daqp_harness"
    source = here / "daqp_harness.c"
    if exe.exists() and exe.stat().st_mtime >= source.stat().st_mtime:
        return exe
    src = cache / f"daqp-{ver}"
    if not (src / "setup.py").exists():
        meta = json.load(urllib.request.urlopen("https://pypi.org/pypi/daqp/json", timeout=60))
        sdist = [u for u in meta["releases"].get(ver, []) if u["packagetype"] == "sdist"]
        if not sdist:
            raise RuntimeError(f"PyPI has no sdist of daqp {ver}")
        # The index may hand out the file's address relative to the page (a mirror does).
        url = urllib.parse.urljoin("https://pypi.org/pypi/daqp/json", sdist[0]["url"])
        data = urllib.request.urlopen(url, timeout=120).read()
        if hashlib.sha256(data).hexdigest() != sdist[0]["digests"]["sha256"]:
            raise RuntimeError("the daqp sdist does not match PyPI's SHA-256")
        cache.mkdir(parents=True, exist_ok=True)
        with tarfile.open(fileobj=io.BytesIO(data)) as tar:
            for member in tar.getmembers():
                name = Path(member.name)
                if name.is_absolute() or ".." in name.parts or not (member.isfile() or member.isdir()):
                    raise RuntimeError(f"unexpected member {member.name} in the daqp sdist")
            tar.extractall(cache)
    flags = re.search(r"extra_compile_args\s*=\s*\[([^\]]*)\]", (src / "setup.py").read_text())
    if not flags:
        raise RuntimeError("no extra_compile_args in the daqp sdist's setup.py")
    flags = re.findall(r"[\"']([^\"']+)[\"']", flags.group(1))
    sources = sorted(str(c) for c in (src / "csrc" / "src").glob("*.c"))
    subprocess.run(
        ["cc", *flags, "-I", str(src / "csrc" / "include"), str(source), *sources, "-lm", "-o", str(exe)],
        check=True,
    )
    return exe


def run_harness(job, H, A, sense, weights, qps):
    """One job through the C harness: `H` (n × n), `A` (the general rows below the simple
    bounds, (m − ms) × n), `sense` (m; the first ms rows simple bounds, as many as n when A has
    no rows), `weights` (rho_l, rho_u, w_l, w_u; m each, all 0 without soft rows), `qps` a list
    of (f, upper, lower). Returns the job's result: solve_us (each warm sample timed around
    daqp_update_ldp + daqp_solve, less the harness clock's own cost, clock_us), own_solve_us
    (DAQP's own solve_time), setup_us, z, iterations, ok."""
    import subprocess
    import tempfile

    n, m = H.shape[0], len(sense)
    ms = m - A.shape[0]
    passes = int(job["passes"])
    nums = lambda v: " ".join(repr(float(x)) for x in v)
    with tempfile.TemporaryDirectory() as tmp:
        path_in, path_out = f"{tmp}/in.txt", f"{tmp}/out.txt"
        with open(path_in, "w") as f:
            mode = 0 if job["mode"] == "cold" else 1
            f.write(f"{n} {m} {ms} {mode} {passes} {len(qps)} {float(job['eps'])!r}\n")
            f.write(nums(H.ravel()) + "\n" + nums(A.ravel()) + "\n")
            f.write(" ".join(map(str, sense)) + "\n")
            for v in weights:
                f.write(nums(v) + "\n")
            for lin, hi, lo in qps:
                f.write(nums(lin) + "\n" + nums(hi) + "\n" + nums(lo) + "\n")
        subprocess.run([str(daqp_harness()), path_in, path_out], check=True)
        lines = open(path_out).read().split("\n")
    solve_us, own_us, setup_us, z, iters, ok = [], [], [], [], [], []
    clock_us = None
    for line in lines:
        words = line.split()
        if not words:
            continue
        if words[0] == "clock_us":
            clock_us = float(words[1])
        elif words[0] == "pass":
            solve_us.append([])
            own_us.append([])
            iters, ok = [], []
        elif words[0] == "setup_us":
            setup_us.append(float(words[1]))
        elif words[0] == "x":
            z.append([float(v) for v in words[1:]])
        else:
            solve_us[-1].append(float(words[0]))
            own_us[-1].append(float(words[1]))
            iters.append(int(words[2]))
            ok.append(int(words[3]) > 0)
    return dict(job, z=z, solve_us=solve_us, own_solve_us=own_us, setup_us=setup_us,
                iterations=iters, ok=ok, clock_us=clock_us)


def run_c_job(job, spec):
    """DaqpSoft's job through the C harness: the same setup, soft weights and updates."""
    soft = DaqpSoft(spec, float(job["eps"]))
    qps = spec["sequences"][job["sequence"]]
    n, hard = soft.n, soft.hard
    m = soft.A.shape[0]
    sense = [0] * hard + [8] * (m - hard)
    rho = [0.0] * hard + [DaqpSoft.RHO_Q] * (m - hard)
    w = [0.0] * hard + [float(x) for x in soft.penalty]
    lists = []
    for qp in qps:
        hi, lo = soft._bounds(qp)
        lists.append((qp["f"], hi, lo))
    return run_harness(job, soft.H, soft.A[n:], sense, (rho, rho, w, w), lists)


def run_box_c_job(job, H, lb, ub, sequences):
    """Daqp's box job (every constraint a simple bound, as Daqp sets it up) through the C
    harness."""
    n = H.shape[0]
    zeros = [0.0] * n
    lists = [(f, ub, lb) for f in sequences[job["sequence"]]]
    return run_harness(job, H, np.zeros((0, n)), [0] * n, (zeros,) * 4, lists)


GENERAL_SOLVERS = {
    "daqp": DaqpSlack,
    "daqp_soft": DaqpSoft,
    "piqp": PiqpSlack,
    "proxqp": ProxQpSlack,
}


def run_general_job(job, spec):
    """As run_job, on a sequence of general-row QPs (one dict per QP)."""
    if job["solver"] == "daqp_soft_c":
        return run_c_job(job, spec)
    qps = spec["sequences"][job["sequence"]]
    solver = GENERAL_SOLVERS[job["solver"]](spec, float(job["eps"]))
    passes = int(job["passes"])
    solve_us, setup_us = [], []
    z, iters, ok = [], [], []
    for p in range(passes):
        last = p == passes - 1
        times = []
        for k, qp in enumerate(qps):
            if job["mode"] == "cold" or k == 0:
                setup_us.append(solver.setup(qp))
            else:
                solver.update(qp)
            x, t, it, good = solver.solve()
            times.append(t)
            if last:
                z.append([float(v) for v in x])
                iters.append(it)
                ok.append(bool(good))
        solve_us.append(times)
    return dict(job, z=z, solve_us=solve_us, setup_us=setup_us, iterations=iters, ok=ok)


def run_job(job, H, lb, ub, sequences):
    if job["solver"] == "daqp_c":
        return run_box_c_job(job, H, lb, ub, sequences)
    fs = [np.asarray(f, dtype=float) for f in sequences[job["sequence"]]]
    solver = SOLVERS[job["solver"]](H, lb, ub, float(job["eps"]))
    passes = int(job["passes"])
    solve_us, setup_us = [], []
    z, iters, ok = [], [], []
    for p in range(passes):
        last = p == passes - 1
        times = []
        for k, f in enumerate(fs):
            if job["mode"] == "cold" or k == 0:
                setup_us.append(solver.setup(f))
            else:
                solver.update(f)
            x, t, it, good = solver.solve()
            times.append(t)
            if last:
                z.append(x.tolist())
                iters.append(it)
                ok.append(bool(good))
        solve_us.append(times)
    return dict(job, z=z, solve_us=solve_us, setup_us=setup_us, iterations=iters, ok=ok)


def export_qp_table(path):
    q = json.load(open(path))
    H, f = np.array(q["H"]), np.array(q["f"])
    lb, ub = np.array(q["lb"]), np.array(q["ub"])
    j_star = q["z_exact_cost"]
    print(f"{path}: n = {len(f)}, J* = {j_star:.12f} (the file's reference solver)")
    print(f"{'solver':<10} {'setup µs':>9} {'solve µs':>9} {'iter':>5} {'gap':>10}  (median of 201)")
    for name, cls in SOLVERS.items():
        eps = {"daqp": 1e-6, "piqp": 1e-8, "proxqp": 1e-5}[name]  # the solvers' defaults
        r = run_job(
            {"solver": name, "eps": eps, "sequence": "k0", "mode": "cold", "passes": 201},
            H, lb, ub, {"k0": [f]},
        )
        z = np.array(r["z"][0])
        j = 0.5 * z @ H @ z + f @ z + q["const"]
        print(
            f"{name:<10} {np.median(r['setup_us']):9.2f} "
            f"{np.median([t[0] for t in r['solve_us']]):9.2f} {r['iterations'][0]:5d} "
            f"{(j - j_star) / abs(j_star):10.2e}"
        )


def main():
    if len(sys.argv) == 2:
        export_qp_table(sys.argv[1])
        return
    if len(sys.argv) != 3:
        sys.exit(__doc__)
    spec = json.load(open(sys.argv[1]))
    if spec.get("kind") == "general":
        results = [run_general_job(job, spec) for job in spec["jobs"]]
        with open(sys.argv[2], "w") as out:
            json.dump({"versions": versions(), "results": results}, out)
        return
    H = np.array(spec["H"], dtype=float)
    lb = np.array(spec["lb"], dtype=float)
    ub = np.array(spec["ub"], dtype=float)
    results = [run_job(job, H, lb, ub, spec["sequences"]) for job in spec["jobs"]]
    with open(sys.argv[2], "w") as out:
        json.dump({"versions": versions(), "results": results}, out)


if __name__ == "__main__":
    main()
