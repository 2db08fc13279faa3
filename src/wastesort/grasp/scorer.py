"""GPD's learned step 6: a logistic model on hand features, fitted to outcomes our simulator
produced (`wastesort grasp-data`, then `wastesort fit-grasp-scorer`).

Fitting is L2-regularised logistic regression by Newton's method (the problem is tiny: seven
features), with k-fold cross-validation reporting accuracy and ROC AUC so a model is only shipped
when it ranks hands better than the prior. The model is a small JSON file: the weights, the
feature names it expects, and how it was made.
"""

from __future__ import annotations

import functools
import json
from pathlib import Path

import numpy as np

from wastesort.errors import WastesortError
from wastesort.text_files import read_text

FEATURES = (
    "points",  # how many cloud points lie between the pads (log)
    "fill",  # their extent along the closing axis over the opening
    "centred",  # 1 − |offset of their centre from the hand's| / half the opening
    "depth",  # how far they reach into the pads, over the pad depth
    "normals_across",  # mean |n · closing| of those points: pads meet surfaces face on
    "tilt",  # the approach's angle to the allowed direction, over the allowed deviation
    "com_along_fingers",  # the object's centroid off the hand along the pads' width (/ 3 cm)
    "com_across",  # and along the closing axis (/ 3 cm)
    "bias",
)
PRIOR_WEIGHTS = np.array([0.6, 1.0, 2.0, 1.5, 2.0, -1.0, -1.0, -0.5, -2.5])


DEFAULT_SCORER = Path(__file__).resolve().parents[3] / "models" / "grasp_scorer.json"


def score(features: np.ndarray, weights: np.ndarray = PRIOR_WEIGHTS) -> np.ndarray:
    """Probability of success under the logistic model."""
    return 1.0 / (1.0 + np.exp(-(np.atleast_2d(features) @ weights)))


def fit_logistic(X: np.ndarray, y: np.ndarray, l2: float = 1e-2, iters: int = 50) -> np.ndarray:
    w = np.zeros(X.shape[1])
    reg = l2 * np.eye(X.shape[1])
    reg[-1, -1] = 0.0  # the bias is not shrunk
    for _ in range(iters):
        p = 1.0 / (1.0 + np.exp(-(X @ w)))
        grad = X.T @ (p - y) + reg @ w
        H = (X * (p * (1 - p))[:, None]).T @ X + reg
        step = np.linalg.solve(H + 1e-9 * np.eye(len(w)), grad)
        w -= step
        if np.abs(step).max() < 1e-8:
            break
    return w


def roc_auc(score: np.ndarray, y: np.ndarray) -> float:
    """Probability that a random success outscores a random failure (ties count half)."""
    pos, neg = score[y == 1], score[y == 0]
    if len(pos) == 0 or len(neg) == 0:
        return float("nan")
    greater = (pos[:, None] > neg[None]).mean()
    ties = (pos[:, None] == neg[None]).mean()
    return float(greater + 0.5 * ties)


def calibration_error(prob: np.ndarray, y: np.ndarray, bins: int = 10) -> float:
    """Expected calibration error: over bins of predicted probability, the gap between the mean
    prediction and the share that succeeded, weighted by the bin's rows. 0 is calibrated."""
    which = np.minimum((prob * bins).astype(int), bins - 1)
    gaps = [abs(prob[which == b].mean() - y[which == b].mean()) * (which == b).sum()
            for b in range(bins) if (which == b).any()]  # fmt: skip
    return float(sum(gaps) / len(y))


def cross_validate(X: np.ndarray, y: np.ndarray, folds: int = 5, seed: int = 0) -> dict:
    idx = np.random.default_rng(seed).permutation(len(y))
    scores = np.empty(len(y))
    for k in range(folds):
        test = idx[k::folds]
        train = np.setdiff1d(idx, test)
        w = fit_logistic(X[train], y[train])
        scores[test] = X[test] @ w
    prior = X @ PRIOR_WEIGHTS
    return {
        "auc_fitted_cv": round(roc_auc(scores, y), 4),
        "auc_prior": round(roc_auc(prior, y), 4),
        "accuracy_fitted_cv": round(float(((scores > 0) == y).mean()), 4),
        # Scores are probabilities: of the hands scored p, about p held.
        "calibration_error_fitted_cv": round(calibration_error(1 / (1 + np.exp(-scores)), y), 4),
        "base_rate": round(float(y.mean()), 4),
    }


def load_outcomes(path: Path) -> tuple[np.ndarray, np.ndarray]:
    if not Path(path).is_file():
        raise WastesortError(f"{path}: no such file; make it with `wastesort grasp-data`")
    X, y = [], []
    for i, line in enumerate(read_text(path, "data").splitlines(), 1):
        try:
            row = json.loads(line)
            if row.get("features") is None:
                continue  # nothing seen, no hand, or out of reach: no outcome to learn from
            X.append([row["features"][f] for f in FEATURES])
            y.append(float(row["success"]))
        except (ValueError, KeyError, TypeError) as e:
            raise WastesortError(f"{path}:{i}: not a grasp outcome row ({e})") from None
    if len(set(y)) < 2:
        raise WastesortError(f"{path}: needs both successes and failures, got {len(y)} rows")
    return np.array(X), np.array(y)


def save_scorer(path: Path, w: np.ndarray, report: dict, made_with: str) -> None:
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    Path(path).write_text(
        json.dumps(
            {
                "features": list(FEATURES),
                "weights": [round(float(v), 6) for v in w],
                "report": report,
                "made_with": made_with,
            },
            indent=1,
        )
    )


@functools.lru_cache
def load_weights(path: Path = DEFAULT_SCORER) -> np.ndarray:
    """The shipped scorer's weights, or the prior when none ships."""
    if not Path(path).is_file():
        return PRIOR_WEIGHTS
    try:
        model = json.loads(Path(path).read_bytes())
        features = model.get("features")
        weights = np.array(model["weights"], float)
    except (ValueError, KeyError, TypeError, AttributeError) as e:
        raise WastesortError(f"{path}: not a grasp scorer ({type(e).__name__})") from None
    if features != list(FEATURES):
        raise WastesortError(f"{path}: made for features {features}, not {FEATURES}")
    if weights.shape != (len(FEATURES),) or not np.isfinite(weights).all():
        raise WastesortError(f"{path}: weights must be {len(FEATURES)} finite numbers")
    return weights
