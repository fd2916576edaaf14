"""Type stubs of the native module ``ibps._ibps`` (re-exported by ``ibps``)."""

from __future__ import annotations

import os
from typing import Any, Literal, Optional, Sequence, Tuple, TypedDict, Union, overload

import numpy as np
import numpy.typing as npt

__version__: str
UNIFORM_RANDOM: str

PathLike = Union[str, "os.PathLike[str]"]
IntArray = npt.NDArray[np.int64]
FloatArray = npt.NDArray[np.float64]
Behaviour = Union[None, str, Sequence[int], npt.NDArray[np.integer[Any]]]
Verdict = Literal["better", "worse", "cant_tell"]
Sampler = Literal["scalar", "lanes"]
Proposal = Literal["paper", "adaptive"]
Rejuvenation = Literal["resample-move", "paper"]
Ellipses = Literal["mixed", "fitted"]
FloatVector = Union[Sequence[float], npt.NDArray[np.floating[Any]], npt.NDArray[np.integer[Any]]]
IntVector = Union[Sequence[int], npt.NDArray[np.integer[Any]]]
History = Sequence[Union["Demonstration", Tuple[FloatVector, Optional[Verdict]]]]
Strategy = Literal[
    "eus", "eus-n", "mutual-information", "volume-removal", "thompson", "eu-optimal", "random"
]

class Demonstration(TypedDict):
    """One item of ``Learner.history()``."""

    features: FloatArray
    verdict: Optional[Verdict]
    states: Optional[IntArray]

class Mdp:
    """A validated tabular MDP: states, actions, sparse transitions, a start distribution and
    state features (one-hot by default). Immutable; pickles and copies exactly."""

    @staticmethod
    def load(path: PathLike) -> Mdp:
        """Reads and validates an ``ibps-mdp/1`` file (FileNotFoundError, ValueError)."""
    @staticmethod
    def from_json(text: str) -> Mdp:
        """Parses and validates an ``ibps-mdp/1`` JSON document."""
    @staticmethod
    def from_dict(document: dict[str, Any]) -> Mdp:
        """Validates an ``ibps-mdp/1`` document given as a dict."""
    @staticmethod
    def from_arrays(
        transitions: npt.ArrayLike,
        features: Optional[npt.ArrayLike] = None,
        start: Union[None, int, FloatVector] = None,
        *,
        name: Optional[str] = None,
        state_names: Optional[Sequence[str]] = None,
        action_names: Optional[Sequence[str]] = None,
    ) -> Mdp:
        """A model from ``transitions[s, a, t]`` (shape (S, A, S)), ``features`` (shape (S, D);
        None: one-hot) and ``start`` (a state, or a distribution of shape (S,); None: state 0)."""
    @staticmethod
    def gridworld(
        rows: int = 5,
        cols: int = 5,
        start: Tuple[int, int] = (2, 2),
        goal: Tuple[int, int] = (0, 4),
        success: float = 0.5,
        nearness: Optional[float] = None,
    ) -> Mdp:
        """A grid world (the paper's 5 x 5 by default): up, down, left, right, stay; one-hot
        features, or with ``nearness = decay`` (in (0, 1), at most 400 cells) each cell
        described by ``decay ** d`` to every cell."""
    @staticmethod
    def from_gymnasium(env: Any, features: Optional[npt.ArrayLike] = None) -> Mdp:
        """Converts a gymnasium environment exposing ``env.unwrapped.P`` (FrozenLake,
        CliffWalking, Taxi): terminal states absorbing, repeated successors merged;
        ``features`` (shape (S, D); None: one-hot) as in ``from_arrays``."""
    def to_json(self) -> str:
        """The model as an ``ibps-mdp/1`` JSON document."""
    def to_dict(self) -> dict[str, Any]:
        """The model as an ``ibps-mdp/1`` document (a dict)."""
    def save(self, path: PathLike) -> None:
        """Writes the model as an ``ibps-mdp/1`` file."""
    @property
    def num_states(self) -> int: ...
    @property
    def num_actions(self) -> int: ...
    @property
    def dim(self) -> int:
        """Feature dimension (the number of states for one-hot features)."""
    @property
    def name(self) -> str: ...
    @property
    def state_names(self) -> Optional[list[str]]: ...
    @property
    def action_names(self) -> Optional[list[str]]: ...
    @property
    def start(self) -> list[Tuple[int, float]]:
        """The start distribution as (state, probability) pairs."""
    @property
    def features(self) -> npt.NDArray[np.float64]:
        """The state features, a num_states x dim array."""
    def transitions(self, state: int, action: int) -> Tuple[IntArray, FloatArray]:
        """(next_states, probabilities) of (state, action)."""
    def sample(self, behaviour: Behaviour = None, horizon: int = 300, seed: int = 0) -> IntArray:
        """The visited states s_0 ... s_{H-1} of a behaviour (None/"random" or a policy)."""
    def optimal_policy(self, utility: FloatVector, gamma: float = 0.95, horizon: int = 300) -> IntArray:
        """The optimal policy for the state reward <utility, phi(s)>."""
    def expected_features(
        self, policy: IntVector, gamma: float = 0.95, horizon: int = 300, normalize: bool = True
    ) -> FloatArray:
        """The expected feature vector u_bar of a policy; <w, u_bar> is its utility under w."""
    def __eq__(self, other: object) -> bool: ...
    def __copy__(self) -> Mdp: ...
    def __deepcopy__(self, memo: dict[int, Any]) -> Mdp: ...
    def __reduce__(self) -> Tuple[Any, Tuple[str]]: ...

def gridworld_utility(
    rows: int = 5, cols: int = 5, goal: Tuple[int, int] = (0, 4), goal_only: bool = False
) -> FloatArray:
    """The paper's grid-world utility w*(s) ~ 2^-d(s), unit-normalised."""

class PoolDemonstration(TypedDict):
    candidate: Optional[int]
    features: FloatArray
    verdict: Optional[Verdict]

class Pool:
    """Candidate behaviours given by their features: an array of shape [N, D], one row per
    candidate, with optional ids, media and feature names."""

    def __init__(
        self,
        features: Union[Sequence[Sequence[float]], npt.NDArray[Any]],
        *,
        ids: Optional[Sequence[str]] = None,
        media: Optional[Sequence[Union[str, Sequence[Sequence[float]], npt.NDArray[Any]]]] = None,
        feature_names: Optional[Sequence[str]] = None,
    ) -> None: ...
    @staticmethod
    def load(path: PathLike) -> Pool:
        """An ibps-pool/1 JSON file or a .npy array of shape [N, D]."""
    @staticmethod
    def from_json(document: str) -> Pool: ...
    def to_json(self) -> str: ...
    def save(self, path: PathLike) -> None:
        """A .npy array when path ends in .npy, else an ibps-pool/1 document."""
    def append(
        self,
        features: Union[Sequence[Sequence[float]], npt.NDArray[Any]],
        *,
        ids: Optional[Sequence[str]] = None,
        media: Optional[Sequence[Union[str, Sequence[Sequence[float]], npt.NDArray[Any]]]] = None,
    ) -> int:
        """Adds candidates; returns the index of the first new one."""
    def argmax(self, w: FloatVector) -> int: ...
    def row(self, index: int) -> FloatArray: ...
    @property
    def features(self) -> npt.NDArray[np.float64]: ...
    @property
    def dim(self) -> int: ...
    @property
    def ids(self) -> Optional[list[str]]: ...
    @property
    def media(self) -> Optional[list[Union[str, FloatArray]]]: ...
    @property
    def feature_names(self) -> Optional[list[str]]: ...
    def __len__(self) -> int: ...
    def __copy__(self) -> Pool: ...
    def __deepcopy__(self, memo: dict[int, Any]) -> Pool: ...
    def __reduce__(self) -> Tuple[Any, Tuple[str]]: ...

class Learner:
    """The IBPS learner: ``ask`` what to demonstrate, ``tell`` the features and the verdict,
    ``best_policy`` for the answer. Every setting of ``ibps run`` is a keyword. Over a pool,
    ``ask`` and ``best`` give candidates' indices and ``tell(index, verdict)`` takes one."""

    def __init__(
        self,
        world: Union[Mdp, Pool],
        *,
        seed: int = 0,
        preset: Optional[Literal["paper", "default"]] = None,
        agent_noise: str = "ridge-integrated:0.25",
        strategy: Strategy = "eus",
        particles: int = 1000,
        ess_ratio: float = 5.0,
        thin: int = 50,
        d_min: float = 0.4,
        d_max: float = 3.0,
        chains: int = 1,
        rejuvenate: bool = True,
        competence_prior: Optional[Tuple[float, float]] = None,
        cant_tell: float = 0.5,
        lapse: float = 0.0,
        restarts: int = 20,
        k_max: int = 20,
        samples: int = 10,
        no_dead_ends: bool = True,
        cant_tell_newer: bool = True,
        feature_candidates: bool = False,
        horizon: int = 300,
        gamma: Optional[float] = None,
        normalize: bool = True,
        sampler: Sampler = "scalar",
        proposal: Proposal = "paper",
        rejuvenation: Rejuvenation = "resample-move",
        moves: int = 5,
        ellipses: Ellipses = "mixed",
    ) -> None: ...
    @staticmethod
    def replay(
        world: Union[Mdp, Pool],
        history: Union[History, Sequence[PoolDemonstration]],
        *,
        seed: int = 0,
        preset: Optional[Literal["paper", "default"]] = None,
        agent_noise: str = "ridge-integrated:0.25",
        strategy: Strategy = "eus",
        particles: int = 1000,
        ess_ratio: float = 5.0,
        thin: int = 50,
        d_min: float = 0.4,
        d_max: float = 3.0,
        chains: int = 1,
        rejuvenate: bool = True,
        competence_prior: Optional[Tuple[float, float]] = None,
        cant_tell: float = 0.5,
        lapse: float = 0.0,
        restarts: int = 20,
        k_max: int = 20,
        samples: int = 10,
        no_dead_ends: bool = True,
        cant_tell_newer: bool = True,
        feature_candidates: bool = False,
        horizon: int = 300,
        gamma: Optional[float] = None,
        normalize: bool = True,
        sampler: Sampler = "scalar",
        proposal: Proposal = "paper",
        rejuvenation: Rejuvenation = "resample-move",
        moves: int = 5,
        ellipses: Ellipses = "mixed",
    ) -> Learner:
        """The learner a history leads to: bit for bit the one that produced it, given the same
        model, seed and settings."""
    def history(self) -> Union[list[Demonstration], list[PoolDemonstration]]:
        """Every demonstration so far: features, verdict, states (when known); over a pool,
        the candidate's index (None for features told directly), features and verdict."""
    @overload
    def ask(self) -> Union[str, IntArray, int]:
        """"random" for the first demonstration, then a policy (one action per state); over a
        pool, a candidate's index (the first drawn uniformly)."""
    @overload
    def ask(self, k: int) -> list[Union[str, IntArray, int]]:
        """At most k (1 to 8) policies to show together for a choice (``choose``), greedy on
        their set EUS; ``["random"]`` before the first demonstration. Over a pool, candidates'
        indices."""
    def features(self, states: IntVector) -> FloatArray:
        """The feature vector u of a trajectory of model states."""
    def tell(self, features: Union[FloatVector, int], verdict: Optional[Verdict] = None) -> Optional[dict[str, Any]]:
        """Records a demonstration and the verdict on it (None for the first); over a pool, a
        candidate's index or the features of a behaviour outside the pool."""
    def choose(
        self,
        features: Union[Sequence[FloatVector], Sequence[int]],
        choice: Union[int, Literal["kept", "cant_tell"]],
    ) -> list[Optional[dict[str, Any]]]:
        """Records the demonstrations shown together (one feature vector per behaviour of
        ``ask(k=K)``, in its order; over a pool, the candidates' indices) and the choice among them and the best so far: the 0-based
        index of the new one named best, "kept" or "cant_tell"; told as one pairwise verdict
        per demonstration, whose updates it returns."""
    def undo(self) -> None:
        """Removes the last verdict and its demonstration."""
    def best_policy(self) -> IntArray:
        """The policy maximising the posterior expected utility."""
    def best(self) -> int:
        """Over a pool: the candidate maximising the posterior expected utility."""
    def posterior_mean(self) -> FloatArray:
        """The posterior mean utility w_bar."""
    def expected_features(self, policy: IntVector) -> FloatArray:
        """u_bar of a policy under the session's horizon, gamma and normalisation."""
    @property
    def ess(self) -> float: ...
    @property
    def n_judgments(self) -> int: ...
    @property
    def n_demonstrations(self) -> int: ...
    @property
    def verdicts(self) -> list[Verdict]: ...
    @property
    def u_best(self) -> Optional[FloatArray]: ...
    @property
    def seed(self) -> int: ...
    @property
    def settings(self) -> dict[str, Any]:
        """Every setting as the constructor's keywords: Learner(mdp, **l.settings) works."""
    @property
    def mdp(self) -> Optional[Mdp]: ...
    @property
    def pool(self) -> Optional[Pool]: ...
    @staticmethod
    def setting_names() -> list[str]:
        """The learner settings that Learner(...) and run(...) take as keywords."""
    def __copy__(self) -> Learner: ...
    def __deepcopy__(self, memo: dict[int, Any]) -> Learner: ...
    def __reduce__(self) -> Tuple[Any, Tuple[dict[str, Any]]]: ...

def run(
    mdp: Optional[Mdp] = None,
    utility: Optional[FloatVector] = None,
    *,
    pool: Optional[Pool] = None,
    runs: int = 1,
    interactions: int = 60,
    seed: int = 0,
    expert_noise: str = "ridge-integrated:0.25",
    setting: Optional[str] = None,
    posterior_all: bool = False,
    timing: bool = True,
    threads: Optional[int] = None,
    preset: Optional[Literal["paper", "default"]] = None,
    agent_noise: str = "ridge-integrated:0.25",
    strategy: Strategy = "eus",
    particles: int = 1000,
    ess_ratio: float = 5.0,
    thin: int = 50,
    d_min: float = 0.4,
    d_max: float = 3.0,
    chains: int = 1,
    rejuvenate: bool = True,
    competence_prior: Optional[Tuple[float, float]] = None,
    cant_tell: Optional[float] = None,
    lapse: float = 0.0,
    restarts: int = 20,
    k_max: int = 20,
    samples: int = 10,
    no_dead_ends: bool = True,
    cant_tell_newer: bool = True,
    feature_candidates: bool = False,
    horizon: int = 300,
    gamma: Optional[float] = None,
    normalize: bool = True,
    sampler: Sampler = "scalar",
    proposal: Proposal = "paper",
    rejuvenation: Rejuvenation = "resample-move",
    moves: int = 5,
    ellipses: Ellipses = "mixed",
) -> list[dict[str, Any]]:
    """Simulated sessions; the rows of the JSON Lines records that ``ibps run`` writes.
    ``cant_tell=None`` (the default) fits it to the simulated expert, which never says "can't
    tell": 0. ``gamma=None`` (the default) is ``max(0.95, 1 - 1/horizon)`` (the paper's preset:
    0.95)."""

@overload
def read_results(path: PathLike) -> list[dict[str, Any]]: ...
@overload
def read_results(path: PathLike, *, header: Literal[True]) -> Tuple[dict[str, Any], list[dict[str, Any]]]: ...
def lemma1_constant(m: float) -> float:
    """Lemma 1's constant L_N(M) = M / 19.6433."""
