"""pbrl.preferences – reward-weight inference from preferences and language (paper Sec. 3.3, Supp. A).

Learners (``fit(data) -> WeightEstimate``): :class:`PairwiseLearner`, :class:`GroupComparisonLearner`,
:class:`LanguageLearner`. Query generators, simulated users, metrics, the Theorem-1 bound and
synthetic sub-reward data live in the modules named after them; this package imports nothing
outside itself.
"""

from pbrl.modules.simplex import project_to_simplex, sample_dirichlet, validate_weights
from pbrl.preferences.comparisons import (
    PREFER_FIRST,
    PREFER_SECOND,
    SKIP,
    GroupComparisons,
    GroupQuery,
    PairwiseComparisons,
)
from pbrl.preferences.estimate import WeightEstimate, WeightLearner
from pbrl.preferences.group import GroupComparisonLearner, GroupQueryGenerator, group_constraint
from pbrl.preferences.group_guarantee import group_size_bound, guarantee_holds
from pbrl.preferences.language import LanguageLearner
from pbrl.preferences.metrics import cosine_similarity, ggi, gini_index, win_rate
from pbrl.preferences.pairwise import PairwiseLearner, PairwiseQueryGenerator
from pbrl.preferences.simulated_users import SimulatedUser

__all__ = [
    "PREFER_FIRST",
    "PREFER_SECOND",
    "SKIP",
    "GroupComparisons",
    "GroupQuery",
    "PairwiseComparisons",
    "WeightEstimate",
    "WeightLearner",
    "GroupComparisonLearner",
    "GroupQueryGenerator",
    "group_constraint",
    "group_size_bound",
    "guarantee_holds",
    "LanguageLearner",
    "cosine_similarity",
    "ggi",
    "gini_index",
    "win_rate",
    "PairwiseLearner",
    "PairwiseQueryGenerator",
    "project_to_simplex",
    "sample_dirichlet",
    "validate_weights",
    "SimulatedUser",
]
