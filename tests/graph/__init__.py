import numpy as np


def rel_rmse(trans, session) -> float:
    """RMS (m) of person 2's root relative to person 1's, against the truth, over the frames where
    both estimates exist (an online tracker answers NaN while it warms up)."""
    tt = [p.truth.trans for p in session.people]
    ok = np.isfinite(trans[0][:, 0]) & np.isfinite(trans[1][:, 0])
    e = (trans[1][ok] - trans[0][ok]) - (tt[1][ok] - tt[0][ok])
    return float(np.sqrt(np.mean(np.sum(e**2, axis=1))))
