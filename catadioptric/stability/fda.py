"""Maps (d) FDA conditioning and (g) k-means clustering."""
from __future__ import annotations

import math

import numpy as np

from catadioptric.features import FDA
from catadioptric.features.evaluation import KMeansClassifier

from .config import StabilityConfig
from .rendered import Rendered, crossing, holdout_accuracy, mean_se


def subspace_angle_deg(A, B) -> float:
    """Largest principal angle between the column spaces of A and B [deg]."""
    qa, _ = np.linalg.qr(A)
    qb, _ = np.linalg.qr(B)
    s = np.linalg.svd(qa.T @ qb, compute_uv=False)
    return float(np.degrees(np.arccos(np.clip(s.min(), -1, 1))))


def map_fda(rd: Rendered, sc: StabilityConfig, *, log=lambda *a: None) -> dict:
    """(d): FDA's accuracy and loading stability against its conditioning."""
    from sklearn.discriminant_analysis import LinearDiscriminantAnalysis
    G, y, train = rd.G, rd.y, rd.train
    rng = np.random.default_rng(sc.seed + 17)
    classes = np.unique(y)

    def fit_eval(X, fitter, n_per_class, reps=5):
        """Fits on ``reps`` random training subsets (n pixels per class, or — n = 0 — a
        random half of the training pixels): the accuracy and the median angle between
        the subspaces of two fits (how stable the loadings are)."""
        accs, loads = [], []
        for rep in range(reps):
            idx = np.flatnonzero(train)
            if n_per_class:
                idx = np.concatenate([rng.choice(idx[y[idx] == c], min(n_per_class,
                                                 int(np.sum(y[idx] == c))), replace=False)
                                      for c in classes])
            else:
                idx = np.concatenate([rng.choice(idx[y[idx] == c],
                                                 max(2, int(np.sum(y[idx] == c)) // 2),
                                                 replace=False) for c in classes])
            W = fitter(X[idx], y[idx])
            loads.append(W)
            accs.append(holdout_accuracy(X @ W, y, train, seed=rep))
        angles = [subspace_angle_deg(loads[i], loads[j]) for i in range(len(loads))
                  for j in range(i + 1, len(loads))]
        m, e = mean_se(accs)
        return {"accuracy": round(m, 4), "se": round(e, 4),
                "loading_angle_deg": round(float(np.median(angles)), 3) if angles else 0.0}

    def ours(g):
        return lambda X, yy: FDA(shrinkage=g).fit(X, yy).loadings_

    def ledoit_wolf(X, yy):
        lda = LinearDiscriminantAnalysis(solver="eigen", shrinkage="auto").fit(X, yy)
        return lda.scalings_[:, :classes.size - 1]

    by_n = [{"train_per_class": n or "half", **fit_eval(G, ours(sc.fda_shrinkage), n)}
            for n in sc.train_per_class]
    by_g = [{"shrinkage": g, **fit_eval(G, ours(g), 0)} for g in sc.shrinkage]
    by_g.append({"shrinkage": "Ledoit-Wolf (scikit-learn)", **fit_eval(G, ledoit_wolf, 0)})
    dup = []
    for k in sc.duplicates:
        X = G
        if k:
            cols = rng.choice(G.shape[1], k)
            X = np.concatenate([G, G[:, cols] * (1 + 1e-3 * rng.standard_normal((1, k)))
                                + 1e-4 * G.std() * rng.standard_normal((G.shape[0], k))], 1)
        for g in (0.0, sc.fda_shrinkage):
            dup.append({"duplicates": k, "shrinkage": g, **fit_eval(X, ours(g), 0)})
    log(f"  (d) training pixels: {[(r['train_per_class'], r['accuracy']) for r in by_n]}")
    # why FDA with one discriminant (2 images) can fall below uniform light
    why = _fda1_vs_uniform(rd, sc.fda_shrinkage)
    best = max(r["accuracy"] for r in by_n)
    ok = [r for r in by_n if r["accuracy"] >= best - 0.01]
    smallest = min((r["train_per_class"] for r in ok if r["train_per_class"] != "half"),
                   default="half")
    return {"train_per_class": by_n, "shrinkage": by_g, "duplicates": dup,
            "fda_1_vs_uniform": why,
            "boundary": {"axis": f"training pixels per class (γ = {sc.fda_shrinkage:g})", "method": "FDA",
                         "value": smallest, "uncertainty": None,
                         "note": "the fewest training pixels per class within 1 point of "
                                 "FDA's best accuracy"}}


def _fda1_vs_uniform(rd: Rendered, shrinkage: float) -> dict:
    """Per-class recall, Fisher ratio and share of pixels: uniform light against the first
    FDA discriminant alone (1 pair: 2 images)."""
    y, train = rd.y, rd.train
    fda = FDA(shrinkage=shrinkage).fit(rd.G[train], y[train])
    w1 = fda.loadings_[:, :1]

    def stats(s):
        s = np.asarray(s, float).reshape(-1, 1)
        clf = KMeansClassifier(np.unique(y).size, seed=0).fit(s[train], y[train])
        pred = clf.predict(s[~train])
        yt = y[~train]
        recall = {rd.setup.classes[k]: round(float(np.mean(pred[yt == k] == k)), 4)
                  for k in np.unique(y)}
        means = np.array([s[y == k].mean() for k in np.unique(y)])
        within = np.mean([s[y == k].var() for k in np.unique(y)])
        pairs = {f"{rd.setup.classes[i]}/{rd.setup.classes[j]}": round(
            float((means[i] - means[j]) ** 2 / within), 2)
            for i in range(len(means)) for j in range(i + 1, len(means))}
        return {"accuracy": round(float(np.mean(pred == yt)), 4), "recall": recall,
                "pairwise_fisher_ratio": pairs}
    share = {rd.setup.classes[k]: round(float(np.mean(y == k)), 4) for k in np.unique(y)}
    u, f1 = stats(rd.U), stats(rd.G @ w1)
    return {"uniform": u, "fda_1": f1, "class_share": share,
            "explanation": "FDA's first discriminant maximises the between-class scatter "
                           "weighted by class size over the pooled within-class scatter: it "
                           "favours separating the class pair that dominates that sum, while "
                           "k-means accuracy counts pixels. Where uniform light already "
                           "separates the majority class from the others and one discriminant "
                           "cannot separate all pairs, the 1-D FDA score merges a pair that "
                           "brightness separates (compare the recalls and pairwise Fisher "
                           "ratios above); the second discriminant restores it."}


def map_clustering(rd: Rendered, sc: StabilityConfig, *, log=lambda *a: None) -> dict:
    """(g): the spread of k-means accuracy over restarts and seeds, and unequal class
    sizes."""
    y, train = rd.y, rd.train
    fda = FDA(shrinkage=sc.fda_shrinkage).fit(rd.G[train], y[train])
    S = rd.G @ fda.loadings_
    inits = []
    for n_init in sc.kmeans_init:
        accs = [holdout_accuracy(S, y, train, seed=s, n_init=n_init)
                for s in range(sc.kmeans_seeds)]
        inits.append({"n_init": n_init, "min": round(min(accs), 4),
                      "median": round(float(np.median(accs)), 4), "max": round(max(accs), 4),
                      "spread": round(max(accs) - min(accs), 4)})
    counts = np.bincount(y)
    major, minor = int(np.argmax(counts)), int(np.argmin(counts))
    rng = np.random.default_rng(sc.seed + 19)
    imb = []
    for ratio in sc.imbalance:
        # every other class subsampled to the smallest of them (so that they are equal),
        # the minority class to 1/ratio of that: others : minority = ratio
        others = [k for k in np.unique(y) if k != minor]
        n_other = int(min(counts[k] for k in others))
        n_min = max(5, int(round(n_other / ratio)))
        keep = np.zeros(y.size, bool)
        for k in others:
            keep[rng.choice(np.flatnonzero(y == k), n_other, replace=False)] = True
        idx = np.flatnonzero(y == minor)
        keep[rng.choice(idx, min(n_min, idx.size), replace=False)] = True
        yy, tt, ss = y[keep], train[keep], S[keep]
        rec, accs = [], []
        for s in range(5):
            clf = KMeansClassifier(np.unique(yy).size, seed=s).fit(ss[tt], yy[tt])
            pred = clf.predict(ss[~tt])
            accs.append(float(np.mean(pred == yy[~tt])))
            rec.append(float(np.mean(pred[yy[~tt] == minor] == minor)))
        imb.append({"ratio": ratio, "minority_pixels": int(min(n_min, idx.size)),
                    "accuracy": round(float(np.mean(accs)), 4),
                    "minority_recall": round(float(np.mean(rec)), 4),
                    "minority_recall_se": round(float(np.std(rec, ddof=1) / math.sqrt(5)), 4)})
    xs = [r["ratio"] for r in imb]
    d = [r["minority_recall"] - 0.5 for r in imb]
    e = [max(r["minority_recall_se"], 1e-3) for r in imb]
    cross = crossing(xs, d, e) if len(xs) > 1 else None
    log(f"  (g) restarts: {[(r['n_init'], r['spread']) for r in inits]}; imbalance: "
        f"{[(r['ratio'], r['minority_recall']) for r in imb]}")
    return {"restarts": inits, "imbalance": imb,
            "minority_class": rd.setup.classes[minor], "majority_class": rd.setup.classes[major],
            "boundary": {"axis": "class-size ratio (others : minority)",
                         "method": "k-means on the FDA scores",
                         "value": cross["value"] if cross else None,
                         "uncertainty": cross["range"] if cross else None,
                         "restart_spread_n_init_1": inits[0]["spread"],
                         "note": "the ratio at which k-means recovers less than half of the "
                                 "minority class (None: not within the grid)"}}
