"""ibps: Interactive Bayesian Policy Search, teach a robot by preference.

A robot demonstrates a behaviour; a fallible teacher says whether it is better or worse than the
best one so far; the robot keeps a Bayesian posterior over the teacher's utility and picks the
next behaviour to show by maximising the Expected Utility of Selection (Akrour, Schoenauer,
Sebag, Souplet: *Interactive Robot Education*). The engine is native (Rust); arrays are numpy.

- :class:`Mdp`: a tabular model (``Mdp.load``, ``Mdp.gridworld``, ``Mdp.from_gymnasium``).
- :class:`Pool`: candidate behaviours given by their features (``Pool(array)``, ``Pool.load``,
  ``ibps.gymnasium.rollouts`` for any gymnasium environment).
- :class:`Learner`: the ask / tell engine over a model (``ask``, ``features``, ``tell``,
  ``best_policy``) or over a pool (``ask`` and ``best`` give candidates' indices,
  ``tell(index, verdict)``).
- :func:`run`: simulated sessions, returning the rows of the JSON Lines records.
- :func:`read_results`: reads a results file of ``ibps run`` / ``ibps sweep``.
- :mod:`ibps.errors`: the exceptions (:class:`Error` and its ``ValueError`` subclasses).

Models and learners pickle and deep-copy exactly; ``learner.history()`` and
:meth:`Learner.replay` export and rebuild a session; Ctrl-C interrupts every long call.

A minimal loop with a simulated teacher who prefers the demonstration closer to the goal::

    import ibps
    mdp = ibps.Mdp.gridworld()
    w_star = ibps.gridworld_utility()
    learner = ibps.Learner(mdp, seed=1, particles=1000, thin=20, restarts=10)
    states = mdp.sample(learner.ask(), horizon=300, seed=0)
    learner.tell(learner.features(states))               # the first demonstration: no verdict
    for t in range(1, 11):
        u = learner.features(mdp.sample(learner.ask(), horizon=300, seed=t))
        learner.tell(u, "better" if u @ w_star > learner.u_best @ w_star else "worse")
    print(learner.best_policy())
"""

from . import errors
from ._ibps import (
    UNIFORM_RANDOM,
    Learner,
    Mdp,
    Pool,
    __version__,
    gridworld_utility,
    lemma1_constant,
    read_results,
    run,
)
from .errors import (
    Error,
    InconsistentError,
    InternalError,
    InvalidInputError,
    OutOfTurnError,
    SettingsError,
)

__all__ = [
    "UNIFORM_RANDOM",
    "Error",
    "InconsistentError",
    "InternalError",
    "InvalidInputError",
    "OutOfTurnError",
    "SettingsError",
    "Learner",
    "Mdp",
    "Pool",
    "__version__",
    "errors",
    "gridworld_utility",
    "lemma1_constant",
    "read_results",
    "run",
]
