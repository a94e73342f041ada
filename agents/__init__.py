"""agents: identification models (HONU and its kin, mechanisms, tanks) and their learners.

Knows nothing of ``honu_gym``: it works on any signals and any Gymnasium environment.
Every model speaks one protocol (:class:`agents.Model`, :mod:`agents.core.protocol`), so
the wrappers, the model environment and the trainers take any of them. The wings:
``core`` (protocol, archive, results, checks), ``learners`` (online and batch),
``units`` (HONU and its kin), ``models`` (mechanism, tanks), ``data`` (recording,
offline training, loading any saved model), ``online`` (engine, wrappers, novelty, SB3
callback, model environment); each uses only the ones before it.

>>> from agents import CNU, NGD
>>> CNU(ny=6, nu=4, n_inputs=1, n_outputs=1).n_weights  # C(11 + 3 - 1, 3)
286

Importing it registers ``agents/HonuModel-v0``: a Gymnasium environment stepping a saved
unit in place of its plant (:class:`agents.online.model_env.ModelEnv`).
"""

import gymnasium as _gymnasium

from agents.core.jit import tell_first_compile as _tell_first_compile
from agents.core.protocol import LinearInParameters, Model
from agents.core.results import FitResult
from agents.core.version import __version__ as __version__
from agents.data.saved import load_model
from agents.data.selection import Selection, SelectionWarning, select
from agents.learners.batch import ConjugateGradient, LevenbergMarquardt
from agents.learners.front import fit_batch
from agents.learners.online import GD, NGD, RLS, Adam, OnlineLearner
from agents.learners.sparse import ForwardSelection, SequentialThreshold
from agents.learners.varpro import VariableProjection
from agents.maths.polynomial import col, n_features, term_names
from agents.models.chain import RigidChain
from agents.models.mechanism import LagrangianHONU, MechanismHONU
from agents.models.tanks import TankCascadeHONU
from agents.online.identifier import HonuIdentifier, VectorHonuIdentifier
from agents.online.novelty import LearningEntropy
from agents.units.complex import CVHONU, ECVHONU, as_complex
from agents.units.honu import CNU, HONU, LNU, QNU
from agents.units.sinusoidal import SinusoidalHONU

_tell_first_compile()  # a fresh install: say that the first calls compile, once

if "agents/HonuModel-v0" not in _gymnasium.registry:
    _gymnasium.register(
        id="agents/HonuModel-v0",
        entry_point="agents.online.model_env:ModelEnv",
        vector_entry_point="agents.online.model_vector_env:ModelVectorEnv",
    )

__all__ = [
    "CNU",
    "CVHONU",
    "ECVHONU",
    "GD",
    "HONU",
    "HonuIdentifier",
    "LearningEntropy",
    "LinearInParameters",
    "Model",
    "load_model",
    "select",
    "SelectionWarning",
    "Selection",
    "LNU",
    "NGD",
    "QNU",
    "SequentialThreshold",
    "SinusoidalHONU",
    "MechanismHONU",
    "LagrangianHONU",
    "RigidChain",
    "TankCascadeHONU",
    "RLS",
    "Adam",
    "ConjugateGradient",
    "FitResult",
    "ForwardSelection",
    "LevenbergMarquardt",
    "VariableProjection",
    "OnlineLearner",
    "VectorHonuIdentifier",
    "as_complex",
    "col",
    "fit_batch",
    "n_features",
    "term_names",
]
