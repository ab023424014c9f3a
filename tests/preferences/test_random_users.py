"""Users whose w* is drawn at random (not the five scenarios): with 10 labels the default estimator
(posterior mean; group: informative skips) must beat the uniform guess by a real margin, where the
paper's MLE does not (issue 13). Fixed seeds; synthetic trajectories (pbrl/preferences/synthetic.py)."""

import numpy as np
import pytest

from pbrl.preferences.group import GroupComparisonLearner
from pbrl.preferences.metrics import cosine_similarity
from pbrl.preferences.pairwise import PairwiseLearner
from pbrl.preferences.sessions import run_group_session, run_pairwise_session
from pbrl.preferences.simulated_users import SimulatedUser
from pbrl.preferences.synthetic import objectnav_model

USERS = 20


def _cosines(method: str, concentration: float, n: int = 10):
    """Mean cosine to w* over USERS random users: (default estimator, paper's MLE, uniform guess)."""
    model = objectnav_model()
    k = model.num_objectives
    w_stars = np.random.default_rng(11).dirichlet(np.full(k, concentration), size=USERS)
    post, mle, uni = [], [], []
    for u, w_star in enumerate(w_stars):
        rng = np.random.default_rng(1000 + u)
        user = SimulatedUser(w_star, seed=2000 + u)
        if method == "pairwise":  # the session's own fit at N is the paper's MLE
            sess = run_pairwise_session(
                PairwiseLearner(estimator="mle"),
                lambda w: model.sample(w, rng),
                user,
                n,
                seed=3000 + u,
                objectives=model.objectives,
            )
            fit = lambda **kw: PairwiseLearner(**kw).fit(sess.data).weights  # noqa: E731
        else:
            sess = run_group_session(
                GroupComparisonLearner(estimator="mle"),
                lambda w: model.sample(w, rng),
                user,
                n,
                2,
                seed=3000 + u,
                objectives=model.objectives,
            )
            fit = lambda **kw: GroupComparisonLearner(**kw).fit(sess.data).weights  # noqa: E731
        post.append(cosine_similarity(fit(num_particles=500), w_star))
        # every query skipped: the paper's estimator has nothing to learn from and keeps the uniform w
        w_mle = sess.estimates[n].weights if n in sess.estimates else np.full(k, 1 / k)
        assert sess.estimates.get(n) is None or sess.estimates[n].method == "mle"
        mle.append(cosine_similarity(w_mle, w_star))
        uni.append(cosine_similarity(np.full(k, 1 / k), w_star))
    return np.mean(post), np.mean(mle), np.mean(uni)


@pytest.mark.parametrize(
    "method, concentration, margin", [("group", 1.0, 0.05), ("group", 0.3, 0.08), ("pairwise", 1.0, 0.05)]
)
def test_posterior_mean_beats_the_uniform_guess_at_n10(method, concentration, margin):
    """Measured with these seeds (posterior / MLE / uniform): group α=1 0.863 / 0.784 / 0.761, group α=0.3
    0.786 / 0.671 / 0.653, pairwise α=1 0.858 / 0.778 / 0.761. (Pairwise at α=0.3 the MLE's pull to a vertex
    suits the sparse w*: 0.842 vs the posterior's 0.818, both far above the uniform 0.653.)"""
    post, mle, uniform = _cosines(method, concentration)
    assert post >= uniform + margin, (post, mle, uniform)
    assert post > mle + 0.03, (post, mle, uniform)
