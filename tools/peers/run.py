#!/usr/bin/env python3
"""The peer side of the asfm benchmarks (issue 13).

Reads what `asfm-peers` exported to tools/peers/data (npy files and asfm.json with asfm's
timings), runs the same work in numpy/LAPACK, scikit-learn, SciPy and Ceres (pyceres), checks
that the results agree and prints one table: task, size, asfm time, peer time, ratio
(asfm / peer), agreement. Times are medians of --runs runs after one warm-up.

    tools/peers/.venv/bin/python tools/peers/run.py [--data DIR] [--runs N] [--only TASKS]

Thread counts: set OPENBLAS_NUM_THREADS / OMP_NUM_THREADS (and RAYON_NUM_THREADS for asfm)
before both programs; run.sh sets all of them to PEERS_THREADS (default 1).
"""

import argparse
import json
import os
import platform
import sys
import time

import numpy as np
import scipy
import scipy.sparse as sp
from scipy.optimize import least_squares
from scipy.spatial.transform import Rotation

try:
    import pyceres
except ImportError:  # setup.sh says so; the Ceres row is skipped
    pyceres = None


CLOCK = time.process_time if os.environ.get("PEERS_CLOCK") == "cpu" else time.perf_counter


def median_time(runs, f):
    """Warm-up, then `runs` timed calls: (median seconds, last result). Wall time, or the
    process's CPU time with PEERS_CLOCK=cpu (as asfm-peers)."""
    out = f()
    times = []
    for _ in range(runs):
        t = CLOCK()
        out = f()
        times.append(CLOCK() - t)
    return float(np.median(times)), out


def cpu_model():
    try:
        with open("/proc/cpuinfo") as fh:
            for line in fh:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown CPU"


# ---------------------------------------------------------------------------------------------
# 1. thin SVD


def task_svd(data, runs, info):
    w = np.load(os.path.join(data, "svd_w.npy"))
    s_asfm = np.load(os.path.join(data, "svd_s_asfm.npy"))
    t, (u, s, vt) = median_time(runs, lambda: np.linalg.svd(w, full_matrices=False))
    rel = np.max(np.abs(s - s_asfm)) / s[0]
    t_vals, s2 = median_time(runs, lambda: np.linalg.svd(w, compute_uv=False))
    rel2 = np.max(np.abs(s2 - s_asfm)) / s2[0]
    rows = [dict(peer="numpy.linalg.svd (LAPACK gesdd)", peer_s=t,
                 agreement=f"max|Δσ|/σ₁ = {rel:.1e}", ok=rel <= 1e-10, target=1.0)]
    if "asfm_values_only_s" in info:
        rows.append(dict(peer="numpy.linalg.svd(compute_uv=False)", peer_s=t_vals,
                         asfm_s=info["asfm_values_only_s"], what="faer singular_values only",
                         agreement=f"max|Δσ|/σ₁ = {rel2:.1e}", ok=rel2 <= 1e-10, target=1.0))
    if "asfm_transposed_s" in info:
        rows.append(dict(peer="numpy.linalg.svd (LAPACK gesdd)", peer_s=t,
                         asfm_s=info["asfm_transposed_s"], what="faer thin SVD of the transpose (P x 2F)",
                         agreement="same matrix, transposed", ok=True, target=1.0))
    return rows


# ---------------------------------------------------------------------------------------------
# 2. spectral clustering


# scikit-learn seeds for the "is the k-means partition fixed by the data" check
SELF_SEEDS = 8


def task_spectral(data, runs, info):
    """The segment stage's spectral step on its largest affinity component, three ways:

    - the same algorithm as asfm from the same starts: sklearn.manifold.spectral_embedding
      (ARPACK, normalized Laplacian, the same k eigenvectors, drop_first=False), the rows
      normalized (Ng-Jordan-Weiss, as asfm), then sklearn KMeans (Lloyd, tol=0: until no label
      changes, asfm's iteration cap) from each of asfm's k-means++ starts (exported rows),
      lowest inertia kept;
    - the same algorithm with scikit-learn's own k-means++ starts (the same number of
      restarts), the way a user would run it;
    - sklearn.cluster.SpectralClustering(affinity='precomputed') as a reference (it clusters
      D^{-1/2} u without the row normalization, so it is not the same algorithm).
    """
    from sklearn.cluster import KMeans, SpectralClustering
    from sklearn.manifold import spectral_embedding
    from sklearn.metrics import adjusted_rand_score

    rows = np.load(os.path.join(data, "spectral_rows.npy"))
    cols = np.load(os.path.join(data, "spectral_cols.npy"))
    wts = np.load(os.path.join(data, "spectral_weights.npy"))
    truth = np.load(os.path.join(data, "spectral_labels_truth.npy"))
    n = info["nodes"]
    a = sp.csr_matrix((wts, (rows, cols)), shape=(n, n))
    sqrt_deg = np.sqrt(np.asarray(a.sum(axis=1)).ravel())
    restarts = info.get("kmeans_restarts", 10)
    max_iter = info.get("kmeans_max_iterations", 100)

    def inertia(x, lab):
        return float(sum(((x[lab == j] - x[lab == j].mean(0)) ** 2).sum() for j in np.unique(lab)))

    out, notes = [], []
    cases = [("", info["k"], info["asfm_s"], f"{n} nodes, k = {info['k']} (stage)")]
    if "k_true" in info:
        cases.append(("_ktrue", info["k_true"], info["asfm_ktrue_s"], f"{n} nodes, k = {info['k_true']} (true parts)"))
    for tag, k, asfm_s, size in cases:
        labels_asfm = np.load(os.path.join(data, f"spectral_labels_asfm{'_ktrue' if tag else ''}.npy"))
        have_starts = os.path.exists(os.path.join(data, f"spectral_kmeans_starts{tag}.npy"))

        def embed():
            emb = spectral_embedding(a, n_components=k, norm_laplacian=True, drop_first=False,
                                     random_state=0)
            return emb / np.linalg.norm(emb, axis=1, keepdims=True)

        t_emb, e = median_time(runs, embed)
        # the embeddings span the same space? (asfm's u vs sklearn's D^{-1/2} u, undone)
        angle = float("nan")
        if os.path.exists(os.path.join(data, f"spectral_embedding_asfm{tag}.npy")):
            u_asfm = np.load(os.path.join(data, f"spectral_embedding_asfm{tag}.npy"))
            raw = spectral_embedding(a, n_components=k, norm_laplacian=True, drop_first=False,
                                     random_state=0) * sqrt_deg[:, None]
            qa, _ = np.linalg.qr(u_asfm)
            qs, _ = np.linalg.qr(raw)
            cos = np.linalg.svd(qa.T @ qs, compute_uv=False).min()
            angle = float(np.sqrt(max(0.0, 1.0 - cos * cos)))
        inertia_asfm = inertia(e, labels_asfm)
        if have_starts:
            starts = np.load(os.path.join(data, f"spectral_kmeans_starts{tag}.npy"))

            def same_starts():
                best = None
                for st in starts:
                    km = KMeans(n_clusters=k, init=e[st], n_init=1, tol=0.0, max_iter=max_iter).fit(e)
                    if best is None or km.inertia_ < best.inertia_:
                        best = km
                return best

            t_km, km = median_time(runs, same_starts)
            ari = adjusted_rand_score(labels_asfm, km.labels_)
            out.append(dict(
                peer=f"spectral_embedding (ARPACK) + NJW rows + KMeans from asfm's {len(starts)} k-means++ starts",
                peer_s=t_emb + t_km, asfm_s=asfm_s, size=size,
                what="the stage's split: block Lanczos embedding + NJW rows + k-means (same starts)",
                agreement=(f"ARI {ari:.4f}; inertia asfm {inertia_asfm:.4f} vs sklearn {km.inertia_:.4f};"
                           f" subspace sin∠ {angle:.1e}; vs truth: asfm {adjusted_rand_score(truth, labels_asfm):.3f}"),
                ok=ari >= 0.99, target=0.2))
        t_own, km_own = median_time(runs, lambda: KMeans(n_clusters=k, n_init=restarts, tol=0.0,
                                                           max_iter=max_iter, random_state=0).fit(e))
        # Is the partition fixed by the data? scikit-learn against itself over seeds (each run
        # its best of n_init restarts): if two of its own runs disagree as much as asfm and
        # scikit-learn do, an ARI across implementations with different starts measures the
        # k-means draw, not the implementations; the same-starts row is then the comparison
        # of the same work.
        seeds = list(range(SELF_SEEDS))
        own_runs = [km_own] + [KMeans(n_clusters=k, n_init=restarts, tol=0.0, max_iter=max_iter,
                                      random_state=sd).fit(e) for sd in seeds[1:]]
        self_ari = [adjusted_rand_score(own_runs[i].labels_, own_runs[j].labels_)
                    for i in range(len(own_runs)) for j in range(i + 1, len(own_runs))]
        cross_ari = [adjusted_rand_score(labels_asfm, r.labels_) for r in own_runs]
        inertias = [r.inertia_ for r in own_runs]
        ari_own = cross_ari[0]
        determined = min(self_ari) >= 0.99
        if determined:
            agreement = (f"ARI {ari_own:.3f}; inertia asfm {inertia_asfm:.4f} vs sklearn "
                         f"{km_own.inertia_:.4f}; sklearn vs itself over {len(own_runs)} seeds: "
                         f"ARI ≥ {min(self_ari):.3f}")
            ok = ari_own >= 0.99
        else:
            agreement = (f"not fixed by the data: sklearn vs itself over {len(own_runs)} seeds "
                         f"ARI {min(self_ari):.3f}–{max(self_ari):.3f} (median "
                         f"{np.median(self_ari):.3f}; inertias {min(inertias):.2f}–{max(inertias):.2f}); "
                         f"asfm vs those runs ARI {min(cross_ari):.3f}–{max(cross_ari):.3f} (median "
                         f"{np.median(cross_ari):.3f}), inertia asfm {inertia_asfm:.4f}; "
                         f"the same work is compared from the same starts (row above)")
            # asfm's draw agrees with scikit-learn's as well as scikit-learn's draws agree
            # with each other.
            ok = np.median(cross_ari) >= min(self_ari)
        out.append(dict(
            peer=f"spectral_embedding (ARPACK) + NJW rows + KMeans (its own k-means++, n_init={restarts})",
            peer_s=t_emb + t_own, asfm_s=asfm_s, size=size,
            what="the stage's split (own starts on each side)",
            agreement=agreement, ok=ok, target=0.2))

        def reference():
            return SpectralClustering(n_clusters=k, affinity="precomputed", assign_labels="kmeans",
                                      random_state=0, n_init=restarts).fit_predict(a)

        t_ref, lab_ref = median_time(runs, reference)
        out.append(dict(
            peer="SpectralClustering (reference: no row normalization)", peer_s=t_ref, asfm_s=asfm_s,
            size=size, what="the stage's split",
            agreement=f"ARI {adjusted_rand_score(labels_asfm, lab_ref):.3f} (a different algorithm)",
            ok=True, target=0.2))
        notes.append(f"k = {k}: sklearn's parts: embedding (ARPACK shift-invert) {t_emb * 1e3:.1f} ms, "
                     f"KMeans from asfm's starts {t_km * 1e3 if have_starts else float('nan'):.1f} ms, "
                     f"KMeans n_init={restarts} {t_own * 1e3:.1f} ms")
    return out, notes


# ---------------------------------------------------------------------------------------------
# 3. one body's rigid problem: asfm-rigid's residuals (crates/rigid/src/problem.rs)
#
#   reprojection  e_ip = π_i(R_i X_p + T_i) − m_ip                   (2 per used sighting)
#   smoothness    √λ log(R_b R_aᵀ),  √λ (T_b + R_b d − T_a − R_a d)    (6 per consecutive pair)
#
# cost = Σ e² (asfm's; SciPy and Ceres report ½ Σ e²). Unknowns: R_i = exp(δ_i) R⁰_i per frame
# (δ_0 fixed: asfm pins the first rotation), T_i, X_p. The 3-dim gauge (X + c, d + c, T − R c)
# is fixed by keeping d at its initial value instead of asfm's centroid constraint: the same
# cost at every point of the orbit, so the same minimum.


def skew(v):
    """Batch [v]×, v (..., 3) -> (..., 3, 3)."""
    z = np.zeros(v.shape[:-1])
    return np.stack([np.stack([z, -v[..., 2], v[..., 1]], -1),
                     np.stack([v[..., 2], z, -v[..., 0]], -1),
                     np.stack([-v[..., 1], v[..., 0], z], -1)], -2)


def skew1(v):
    """[v]× of one vector (fast path for the Ceres callbacks)."""
    return np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])


def left_jacobian(phi):
    """J_l(φ): exp(φ + ε) ≈ exp(J_l ε) exp(φ). Batch (..., 3) -> (..., 3, 3)."""
    th2 = np.sum(phi * phi, -1)[..., None, None]
    th = np.sqrt(th2)
    small = th2 < 1e-10
    ths = np.where(small, 1.0, th)
    a = np.where(small, 0.5 - th2 / 24.0, (1.0 - np.cos(ths)) / (ths * ths))
    b = np.where(small, 1.0 / 6.0 - th2 / 120.0, (ths - np.sin(ths)) / (ths ** 3))
    k = skew(phi)
    return np.eye(3) + a * k + b * (k @ k)


def left_jacobian_inverse(phi):
    """J_l⁻¹(φ) (asfm so3::left_jacobian_inverse). Batch."""
    th2 = np.sum(phi * phi, -1)[..., None, None]
    th = np.sqrt(th2)
    small = th2 < 1e-8
    ths = np.where(small, 1.0, th)
    c = np.where(small, 1.0 / 12.0 + th2 / 720.0,
                 1.0 / (ths * ths) - (1.0 + np.cos(ths)) / (2.0 * ths * np.sin(ths)))
    k = skew(phi)
    return np.eye(3) - 0.5 * k + c * (k @ k)


class RigidProblem:
    def __init__(self, data, lam):
        ld = lambda name: np.load(os.path.join(data, f"rigid_{name}.npy"))
        self.rcw, self.cc, self.k = ld("cam_from_w"), ld("cam_center"), ld("cam_k")
        self.of, self.op, self.uv = ld("obs_frame"), ld("obs_point"), ld("obs_uv")
        self.r0, self.t0, self.x0 = ld("init_rot"), ld("init_t"), ld("init_shape")
        self.d = ld("init_origin")
        self.lam = lam
        self.sq = np.sqrt(lam)
        self.nf, self.np = self.r0.shape[0], self.x0.shape[0]
        self.no = self.of.shape[0]
        # unknown layout: δ_1..δ_{nf-1} (3 each), T_0..T_{nf-1}, X_0..X_{np-1}
        self.o_t = 3 * (self.nf - 1)
        self.o_x = self.o_t + 3 * self.nf
        self.n = self.o_x + 3 * self.np
        self.m = 2 * self.no + 6 * (self.nf - 1)

    def x_init(self):
        return np.concatenate([np.zeros(3 * (self.nf - 1)), self.t0.ravel(), self.x0.ravel()])

    def unpack(self, x):
        delta = np.vstack([np.zeros((1, 3)), x[: self.o_t].reshape(-1, 3)])
        t = x[self.o_t: self.o_x].reshape(-1, 3)
        xs = x[self.o_x:].reshape(-1, 3)
        rot = (Rotation.from_rotvec(delta) * Rotation.from_matrix(self.r0)).as_matrix()
        return delta, rot, t, xs

    def residuals(self, x):
        _, rot, t, xs = self.unpack(x)
        f, p = self.of, self.op
        q = np.einsum("nij,nj->ni", rot[f], xs[p]) + t[f]
        y = np.einsum("nij,nj->ni", self.rcw[f], q - self.cc[f])
        kk = self.k[f]
        e = np.stack([kk[:, 0] * y[:, 0] / y[:, 2] + kk[:, 2] - self.uv[:, 0],
                      kk[:, 1] * y[:, 1] / y[:, 2] + kk[:, 3] - self.uv[:, 1]], -1)
        rel = Rotation.from_matrix(rot[1:]) * Rotation.from_matrix(rot[:-1]).inv()
        phi = rel.as_rotvec()
        rd = rot @ self.d
        tr = (t[1:] + rd[1:]) - (t[:-1] + rd[:-1])
        return np.concatenate([e.ravel(), self.sq * np.stack([phi, tr], 1).ravel()])

    def cost(self, x):
        r = self.residuals(x)
        return float(r @ r)

    def jac_pattern(self):
        """(rows, cols) of every structural nonzero, in the order jacobian() fills them."""
        rows, cols = [], []
        f, p = self.of, self.op
        base = 2 * np.arange(self.no)
        for comp in range(2):
            r = base + comp
            for c in range(3):  # δ_f (frame 0 has none)
                keep = f > 0
                rows.append(r[keep]); cols.append(3 * (f[keep] - 1) + c)
            for c in range(3):
                rows.append(r); cols.append(self.o_t + 3 * f + c)
            for c in range(3):
                rows.append(r); cols.append(self.o_x + 3 * p + c)
        a = np.arange(self.nf - 1)
        b = a + 1
        for blk in range(2):  # rotation then translation smoothness
            for comp in range(3):
                r = 2 * self.no + 6 * a + 3 * blk + comp
                for c in range(3):
                    keep = a > 0
                    rows.append(r[keep]); cols.append(3 * (a[keep] - 1) + c)
                    rows.append(r); cols.append(3 * (b - 1) + c)
                if blk == 1:
                    for c in range(3):
                        rows.append(r); cols.append(self.o_t + 3 * a + c)
                        rows.append(r); cols.append(self.o_t + 3 * b + c)
        return np.concatenate(rows), np.concatenate(cols)

    def jacobian(self, x):
        delta, rot, t, xs = self.unpack(x)
        f, p = self.of, self.op
        jl = left_jacobian(delta)
        rx = np.einsum("nij,nj->ni", rot[f], xs[p])
        q = rx + t[f]
        y = np.einsum("nij,nj->ni", self.rcw[f], q - self.cc[f])
        kk = self.k[f]
        iz = 1.0 / y[:, 2]
        de_dy = np.zeros((self.no, 2, 3))
        de_dy[:, 0, 0] = kk[:, 0] * iz
        de_dy[:, 0, 2] = -kk[:, 0] * y[:, 0] * iz * iz
        de_dy[:, 1, 1] = kk[:, 1] * iz
        de_dy[:, 1, 2] = -kk[:, 1] * y[:, 1] * iz * iz
        de_dq = de_dy @ self.rcw[f]
        j_rot = de_dq @ (-skew(rx)) @ jl[f]
        j_x = de_dq @ rot[f]
        vals = []
        for comp in range(2):
            for c in range(3):
                vals.append(j_rot[f > 0, comp, c])
            for c in range(3):
                vals.append(de_dq[:, comp, c])
            for c in range(3):
                vals.append(j_x[:, comp, c])
        a = np.arange(self.nf - 1)
        b = a + 1
        rel = Rotation.from_matrix(rot[b]) * Rotation.from_matrix(rot[a]).inv()
        jli = left_jacobian_inverse(rel.as_rotvec())
        # rotation smoothness: dφ/dδ_a = −J_l⁻¹(φ)ᵀ J_l(δ_a), dφ/dδ_b = J_l⁻¹(φ) J_l(δ_b)
        jra = -self.sq * np.swapaxes(jli, -1, -2) @ jl[a]
        jrb = self.sq * jli @ jl[b]
        # translation smoothness: d/dδ_a = [R_a d]× J_l(δ_a), d/dδ_b = −[R_b d]× J_l(δ_b)
        rd = rot @ self.d
        jta = self.sq * skew(rd[a]) @ jl[a]
        jtb = -self.sq * skew(rd[b]) @ jl[b]
        for blk, (ja, jb) in enumerate([(jra, jrb), (jta, jtb)]):
            for comp in range(3):
                for c in range(3):
                    vals.append(ja[a > 0, comp, c])
                    vals.append(jb[:, comp, c])
                if blk == 1:
                    for c in range(3):
                        vals.append(np.full(self.nf - 1, -self.sq if c == comp else 0.0))
                        vals.append(np.full(self.nf - 1, self.sq if c == comp else 0.0))
        return np.concatenate(vals)


def check_jacobian(pb, x):
    """Central differences on a few columns (a guard that the analytic Jacobian is right)."""
    rows, cols = pb.jac_pattern()
    j = sp.csc_matrix((pb.jacobian(x), (rows, cols)), shape=(pb.m, pb.n)).toarray()
    worst = 0.0
    for c in np.linspace(0, pb.n - 1, 25).astype(int):
        h = 1e-6 * max(1.0, abs(x[c]))
        xp, xm = x.copy(), x.copy()
        xp[c] += h
        xm[c] -= h
        fd = (pb.residuals(xp) - pb.residuals(xm)) / (2 * h)
        worst = max(worst, np.max(np.abs(fd - j[:, c])) / max(1.0, np.max(np.abs(fd))))
    return worst


def scipy_rigid(pb, ftol, fd=False):
    x0 = pb.x_init()
    rows, cols = pb.jac_pattern()
    if fd:
        pattern = sp.csr_matrix((np.ones(rows.size), (rows, cols)), shape=(pb.m, pb.n))
        return least_squares(pb.residuals, x0, jac="2-point", jac_sparsity=pattern, method="trf",
                             x_scale="jac", tr_options={"atol": 1e-12, "btol": 1e-12},
                             ftol=ftol, xtol=None, gtol=None, max_nfev=1000)

    def jac(x):
        return sp.csr_matrix((pb.jacobian(x), (rows, cols)), shape=(pb.m, pb.n))

    # x_scale='jac' and tight LSMR tolerances: with SciPy's defaults the inexact steps stall
    # (1 000 evaluations, cost still 1.7e-3 above the minimum); with these it converges by ftol
    return least_squares(pb.residuals, x0, jac=jac, method="trf", tr_solver="lsmr",
                         x_scale="jac", tr_options={"atol": 1e-12, "btol": 1e-12},
                         ftol=ftol, xtol=None, gtol=None, max_nfev=1000)


def ceres_rigid(pb, ftol, threads):
    """The same residuals as Ceres cost functions with analytic Jacobians, one residual block
    per sighting and per consecutive frame pair; DENSE_SCHUR eliminates the points as asfm
    does."""
    rows = pb.rcw
    # R_f = exp(δ_f) R⁰_f and J_l(δ_f), cached per frame: all sightings of a frame share them
    cache = {}

    def frame_rotation(f, dl):
        key = (float(dl[0]), float(dl[1]), float(dl[2]))
        hit = cache.get(f)
        if hit is None or hit[0] != key:
            rot = Rotation.from_rotvec(dl).as_matrix() @ pb.r0[f]
            hit = (key, rot, left_jacobian(np.asarray(dl)))
            cache[f] = hit
        return hit[1], hit[2]

    class Reproj(pyceres.CostFunction):
        def __init__(self, f, uv):
            pyceres.CostFunction.__init__(self)
            self.set_num_residuals(2)
            self.set_parameter_block_sizes([3, 3, 3] if f > 0 else [3, 3])
            self.f, self.uv = f, uv
            self.rcw, self.c, self.k, self.r0 = rows[f], pb.cc[f], pb.k[f], pb.r0[f]

        def Evaluate(self, params, residuals, jacobians):
            if self.f > 0:
                dl, t, x = params
                rot, jl = frame_rotation(self.f, dl)
            else:
                t, x = params
                rot, jl = self.r0, None
            rx = rot @ x
            y = self.rcw @ (rx + t - self.c)
            iz = 1.0 / y[2]
            fx, fy, cx, cy = self.k
            residuals[0] = fx * y[0] * iz + cx - self.uv[0]
            residuals[1] = fy * y[1] * iz + cy - self.uv[1]
            if jacobians is not None:
                de_dy = np.array([[fx * iz, 0.0, -fx * y[0] * iz * iz],
                                  [0.0, fy * iz, -fy * y[1] * iz * iz]])
                de_dq = de_dy @ self.rcw
                jacs = [de_dq, de_dq @ rot]
                if self.f > 0:
                    jacs.insert(0, de_dq @ (-skew1(rx)) @ jl)
                for i, jm in enumerate(jacs):
                    if jacobians[i] is not None:
                        jacobians[i][:] = jm.ravel()
            return True

    class Smooth(pyceres.CostFunction):
        """√λ log(R_b R_aᵀ) and √λ (T_b + R_b d − T_a − R_a d) for frames a, b = a + 1."""

        def __init__(self, a):
            pyceres.CostFunction.__init__(self)
            self.a = a
            self.set_num_residuals(6)
            self.set_parameter_block_sizes(([3] if a > 0 else []) + [3, 3, 3])

        def Evaluate(self, params, residuals, jacobians):
            a = self.a
            if a > 0:
                da, db, ta, tb = params
            else:
                db, ta, tb = params
                da = np.zeros(3)
            ra = Rotation.from_rotvec(da).as_matrix() @ pb.r0[a]
            rb = Rotation.from_rotvec(db).as_matrix() @ pb.r0[a + 1]
            phi = (Rotation.from_matrix(rb) * Rotation.from_matrix(ra).inv()).as_rotvec()
            rda, rdb = ra @ pb.d, rb @ pb.d
            s = pb.sq
            residuals[0:3] = s * phi
            residuals[3:6] = s * (tb + rdb - ta - rda)
            if jacobians is not None:
                jli = left_jacobian_inverse(phi)
                jla, jlb = left_jacobian(da), left_jacobian(db)
                eye = np.eye(3)
                j_da = np.vstack([-s * jli.T @ jla, s * skew(rda) @ jla])
                j_db = np.vstack([s * jli @ jlb, -s * skew(rdb) @ jlb])
                j_ta = np.vstack([np.zeros((3, 3)), -s * eye])
                j_tb = np.vstack([np.zeros((3, 3)), s * eye])
                jacs = ([j_da] if a > 0 else []) + [j_db, j_ta, j_tb]
                for i, jm in enumerate(jacs):
                    if jacobians[i] is not None:
                        jacobians[i][:] = jm.ravel()
            return True

    deltas = [np.zeros(3) for _ in range(pb.nf)]
    ts = [pb.t0[f].copy() for f in range(pb.nf)]
    xs = [pb.x0[p].copy() for p in range(pb.np)]
    prob = pyceres.Problem()
    keep = []
    for o in range(pb.no):
        f, p = int(pb.of[o]), int(pb.op[o])
        cf = Reproj(f, pb.uv[o].copy())
        keep.append(cf)
        blocks = ([deltas[f]] if f > 0 else []) + [ts[f], xs[p]]
        prob.add_residual_block(cf, None, blocks)
    for a in range(pb.nf - 1):
        cf = Smooth(a)
        keep.append(cf)
        blocks = ([deltas[a]] if a > 0 else []) + [deltas[a + 1], ts[a], ts[a + 1]]
        prob.add_residual_block(cf, None, blocks)
    opts = pyceres.SolverOptions()
    opts.linear_solver_type = pyceres.LinearSolverType.DENSE_SCHUR
    opts.trust_region_strategy_type = pyceres.TrustRegionStrategyType.LEVENBERG_MARQUARDT
    opts.function_tolerance = ftol
    opts.gradient_tolerance = 1e-30
    opts.parameter_tolerance = 1e-30
    opts.max_num_iterations = 1000
    opts.num_threads = threads
    opts.minimizer_progress_to_stdout = False
    opts.logging_type = pyceres.LoggingType.SILENT
    summary = pyceres.SolverSummary()
    pyceres.solve(opts, prob, summary)
    x = np.concatenate([np.concatenate(deltas[1:]) if pb.nf > 1 else np.zeros(0),
                        np.concatenate(ts), np.concatenate(xs)])
    return summary, x


def task_rigid(data, runs, info, threads, scipy_fd):
    pb = RigidProblem(data, info["lambda"])
    x0 = pb.x_init()
    c0 = pb.cost(x0)
    init_rel = abs(c0 - info["init_cost"]) / info["init_cost"]
    jac_err = check_jacobian(pb, x0)
    target = info["final_cost"]
    ftol = 1e-10  # asfm's rule: stop when an accepted step lowers the cost by < 1e-10 of it
    out = []
    t, res = median_time(runs, lambda: scipy_rigid(pb, ftol))
    c = 2.0 * res.cost
    rel = abs(c - target) / target
    out.append(dict(peer="SciPy least_squares trf, analytic sparse J (lsmr)", peer_s=t,
                    agreement=f"cost {c:.10e} vs asfm {target:.10e}: rel {rel:.1e}; nfev {res.nfev}",
                    ok=rel <= 1e-6, target=0.2))
    if scipy_fd:
        t, res = median_time(runs, lambda: scipy_rigid(pb, ftol, fd=True))
        c = 2.0 * res.cost
        rel = abs(c - target) / target
        out.append(dict(peer="SciPy least_squares trf, 2-point J with jac_sparsity (lsmr)", peer_s=t,
                        agreement=f"cost {c:.10e}: rel {rel:.1e}; nfev {res.nfev}, njev {res.njev}",
                        ok=rel <= 1e-6, target=0.2))
    if pyceres is not None:
        t, (summary, x) = median_time(runs, lambda: ceres_rigid(pb, ftol, threads))
        c = 2.0 * summary.final_cost
        rel = abs(c - target) / target
        out.append(dict(peer="Ceres (pyceres, Python cost functions, DENSE_SCHUR LM), wall", peer_s=t,
                        agreement=f"cost {c:.10e}: rel {rel:.1e}; {summary.num_successful_steps} steps",
                        ok=rel <= 1e-6, target=1.0))
        # Ceres' own work: its total minus the time in the Python residual/Jacobian callbacks
        # (what Ceres would need with compiled cost functions, less their evaluation time)
        own = (summary.total_time_in_seconds - summary.residual_evaluation_time_in_seconds
               - summary.jacobian_evaluation_time_in_seconds)
        out.append(dict(peer="Ceres, own time (total − Python callback evaluation)", peer_s=own,
                        agreement=f"linear solver {summary.linear_solver_time_in_seconds * 1e3:.0f} ms of it",
                        ok=rel <= 1e-6, target=1.0))
    notes = [f"rigid: init cost here {c0:.10e} vs asfm's PreparedBody::cost {info['init_cost']:.10e} (rel {init_rel:.1e});"
             f" analytic vs central-difference Jacobian: {jac_err:.1e};"
             f" PreparedBody::cost of asfm's final state vs the cost fit reports: rel "
             f"{abs(info['state_final_cost'] - target) / target:.1e}; asfm {info['iterations']} LM iterations;"
             f" fit_body with the same parameters {info['fit_body_s'] * 1e3:.1f} ms, its prepare_body (init)"
             f" {info['init_s'] * 1e3:.1f} ms"]
    return out, notes


# ---------------------------------------------------------------------------------------------
# 4. rank-4 factorization with missing data: crates/factor/src/lowrank.rs `solve_from`, ported
# (damped Gauss-Newton on the variable-projection cost with the Kaufman Jacobian).


def lr_solve_v(mz, maskf, u):
    g = np.einsum("ij,ia,ib->jab", maskf, u, u)
    rhs = np.einsum("ij,ia->ja", mz, u)
    try:
        l = np.linalg.cholesky(g)
    except np.linalg.LinAlgError:
        return None
    v = np.linalg.solve(g, rhs[..., None])[..., 0]
    del l
    r = (mz - u @ v.T) * maskf
    cost = float(np.sum(r * r))
    return (v, cost) if np.isfinite(cost) else None


def lr_solve_from(m, mask, u0, max_iterations=300, tol=1e-10):
    rows, r = u0.shape
    maskf = mask.astype(float)
    mz = np.where(mask, m, 0.0)
    observed = int(mask.sum())
    obs_rows = [np.flatnonzero(mask[:, j]) for j in range(m.shape[1])]
    idx_of = [(o[:, None] * r + np.arange(r)).ravel() for o in obs_rows]
    nparam = rows * r
    u = np.linalg.qr(u0)[0]
    sv = lr_solve_v(mz, maskf, u)
    if sv is None:
        return np.inf, 0
    v, cost = sv
    lam, it, converged = 1e-3, 0, False
    while it < max_iterations:
        it += 1
        h = np.zeros((nparam, nparam))
        g = np.zeros(nparam)
        for j, o in enumerate(obs_rows):
            uj = u[o]
            p_perp = np.eye(o.size) - uj @ np.linalg.solve(uj.T @ uj, uj.T)
            vj = v[j]
            e = mz[o, j] - uj @ vj
            idx = idx_of[j]
            g[idx] += np.outer(e, vj).ravel()
            h[np.ix_(idx, idx)] += np.kron(p_perp, np.outer(vj, vj))
        scale = np.trace(h) / nparam
        scale = scale if scale > 0 else 1.0
        accepted = False
        while lam < 1e12:
            hd = h + lam * scale * np.eye(nparam)
            try:
                c = np.linalg.cholesky(hd)
            except np.linalg.LinAlgError:
                lam *= 10.0
                continue
            delta = scipy.linalg.cho_solve((c, True), g)
            u_new = u + delta.reshape(rows, r)
            sv = lr_solve_v(mz, maskf, u_new)
            if sv is not None and sv[1] < cost:
                decrease = (cost - sv[1]) / max(cost, np.finfo(float).tiny)
                u = np.linalg.qr(u_new)[0]
                sv2 = lr_solve_v(mz, maskf, u)
                v, cost = sv2 if sv2 is not None else sv
                lam = max(lam * 0.1, 1e-12)
                accepted = True
                if decrease < tol:
                    converged = True
                break
            lam *= 10.0
        if not accepted:
            break
        if converged or cost <= 1e-28 * observed:
            break
    return float(np.sqrt(cost / observed)), it


def task_lowrank(data, runs, info):
    import scipy.linalg  # noqa: F401  (cho_solve)

    m = np.load(os.path.join(data, "lowrank_m.npy"))
    starts = np.load(os.path.join(data, "lowrank_starts.npy"))
    rms_asfm = np.load(os.path.join(data, "lowrank_rms_asfm.npy"))
    mask = ~np.isnan(m)
    times, rms, its = [], [], []
    for s in range(starts.shape[0]):
        t, (x, it) = median_time(max(1, min(runs, 2)), lambda: lr_solve_from(m, mask, starts[s]))
        times.append(t)
        rms.append(x)
        its.append(it)
    rms = np.array(rms)
    rel = np.abs(rms - rms_asfm) / rms_asfm
    best = rms.min()
    same = int(np.sum(rel <= 1e-6))
    return [dict(peer="numpy port of the same VarPro damped GN", peer_s=float(np.median(times)),
                 agreement=(f"best RMS {best:.6f} vs asfm {rms_asfm.min():.6f}; per start within 1e-6: "
                            f"{same}/{len(rms)} (max rel {rel.max():.1e})"),
                 ok=same == len(rms), target=0.2)]


# ---------------------------------------------------------------------------------------------


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    here = os.path.dirname(os.path.abspath(__file__))
    ap.add_argument("--data", default=os.path.join(here, "data"))
    ap.add_argument("--runs", type=int, default=5)
    ap.add_argument("--only", default="svd,spectral,rigid,lowrank")
    ap.add_argument("--no-scipy-fd", dest="scipy_fd", action="store_false",
                    help="skip SciPy with finite differences and jac_sparsity")
    args = ap.parse_args()
    with open(os.path.join(args.data, "asfm.json")) as fh:
        asfm = json.load(fh)
    only = args.only.split(",")
    threads = int(os.environ.get("OPENBLAS_NUM_THREADS", os.environ.get("OMP_NUM_THREADS", "0")) or 0)
    rows, notes = [], []
    tasks = asfm["tasks"]
    for name in only:
        if name not in tasks:
            continue
        info = tasks[name]
        print(f"run.py: {name} ...", file=sys.stderr, flush=True)
        if name == "svd":
            got = task_svd(args.data, args.runs, info)
        elif name == "spectral":
            got, more = task_spectral(args.data, args.runs, info)
            notes.extend(f"spectral: {m}" for m in more)
            notes.append(f"spectral: asfm_segment::split_component vs the stage's spectral labels (steps 3-4): "
                         f"ARI {info['ari_component_vs_stage']:.3f}; component {info['component']} of "
                         f"{info['components']}; asfm's parts (k = {info['k']}): block Lanczos embedding "
                         f"{info.get('eigen_s', float('nan')) * 1e3:.1f} ms, k-means ({info.get('kmeans_restarts', 10)} restarts) "
                         f"{info.get('kmeans_s', float('nan')) * 1e3:.1f} ms")
        elif name == "rigid":
            got, more = task_rigid(args.data, args.runs, info, max(threads, 1), args.scipy_fd)
            notes.extend(more)
        elif name == "lowrank":
            got = task_lowrank(args.data, args.runs, info)
        else:
            continue
        for g in got:
            rows.append((name, info, g))

    import sklearn
    print(f"# asfm vs peers — {cpu_model()}, {os.cpu_count()} logical CPUs")
    print(f"# asfm: rayon threads {asfm['rayon_threads']}, faer {asfm['faer_parallelism']}; "
          f"peers: OPENBLAS_NUM_THREADS={os.environ.get('OPENBLAS_NUM_THREADS', 'unset')}, "
          f"OMP_NUM_THREADS={os.environ.get('OMP_NUM_THREADS', 'unset')}")
    print(f"# Python {platform.python_version()}, numpy {np.__version__}, scipy {scipy.__version__}, "
          f"scikit-learn {sklearn.__version__}, pyceres {getattr(pyceres, '__version__', 'absent') if pyceres else 'absent'}")
    print(f"# scene: {asfm['scene']}; medians of {asfm['runs']} (asfm) / {args.runs} (peers) runs; "
          f"clock: {asfm.get('clock', 'wall')} (asfm) / {'cpu' if CLOCK is time.process_time else 'wall'} (peers)")
    print()
    print("| task | size | asfm | peer | asfm time | peer time | ratio | target | agreement |")
    print("|---|---|---|---|---:|---:|---:|---:|---|")
    for name, info, g in rows:
        asfm_s = g.get("asfm_s", info["asfm_s"])
        ratio = asfm_s / g["peer_s"] if g["peer_s"] > 0 else float("nan")
        met = "ok" if ratio <= g["target"] else "MISSED"
        agree = ("" if g["ok"] else "DISAGREE: ") + g["agreement"]
        print(f"| {name} | {g.get('size', info['size'])} | {g.get('what', info['what'])} | {g['peer']} "
              f"| {asfm_s * 1e3:.2f} ms | {g['peer_s'] * 1e3:.2f} ms | {ratio:.3f} | ≤ {g['target']} {met} "
              f"| {agree} |")
    if notes:
        print()
        for n in notes:
            print(f"- {n}")


if __name__ == "__main__":
    main()
