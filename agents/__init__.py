"""agents: HONU identification units and their online and batch learners.

Knows nothing of ``honu_gym``: it works on any signals and any Gymnasium environment.

>>> from agents import CNU, NGD
>>> CNU(ny=6, nu=4, n_inputs=1, n_outputs=1).n_weights  # C(11 + 3 - 1, 3)
286
"""

__version__ = "0.1.0"

from agents.batch import ConjugateGradient, LevenbergMarquardt, fit_batch  # noqa: E402
from agents.complex_units import CVHONU, ECVHONU, as_complex  # noqa: E402
from agents.features import col, n_features, term_names  # noqa: E402
from agents.identifier import HonuIdentifier, VectorHonuIdentifier  # noqa: E402
from agents.novelty import LearningEntropy  # noqa: E402
from agents.online import GD, NGD, RLS, Adam, OnlineLearner  # noqa: E402
from agents.results import FitResult  # noqa: E402
from agents.units import CNU, HONU, LNU, QNU  # noqa: E402

__all__ = [
    "CNU",
    "CVHONU",
    "ECVHONU",
    "GD",
    "HONU",
    "HonuIdentifier",
    "LearningEntropy",
    "LNU",
    "NGD",
    "QNU",
    "RLS",
    "Adam",
    "ConjugateGradient",
    "FitResult",
    "LevenbergMarquardt",
    "OnlineLearner",
    "VectorHonuIdentifier",
    "as_complex",
    "col",
    "fit_batch",
    "n_features",
    "term_names",
]
