"""The ask / tell loop."""

import numpy as np
import pytest

import ibps


def teach(learner, mdp, w_star, interactions, first_seed=0):
    """A noiseless simulated teacher: "better" when the new demonstration has more true utility."""
    learner.tell(learner.features(mdp.sample(learner.ask(), 300, first_seed)))
    for t in range(1, interactions + 1):
        u = learner.features(mdp.sample(learner.ask(), 300, first_seed + t))
        learner.tell(u, "better" if u @ w_star > learner.u_best @ w_star else "worse")


def test_ask_tell_loop(small):
    mdp, w = ibps.Mdp.gridworld(), ibps.gridworld_utility()
    learner = ibps.Learner(mdp, seed=5, **small)
    assert learner.ask() == "random" == ibps.UNIFORM_RANDOM
    states = mdp.sample(learner.ask(), 300, 0)
    u0 = learner.features(states)
    assert u0.shape == (25,) and u0.sum() == pytest.approx(1.0)
    assert learner.tell(u0) is None
    assert (learner.n_demonstrations, learner.n_judgments) == (1, 0)
    policy = learner.ask()
    assert isinstance(policy, np.ndarray) and policy.dtype == np.int64 and policy.shape == (25,)
    np.testing.assert_array_equal(policy, learner.ask())  # asking changes nothing
    u = learner.features(mdp.sample(policy, 300, 1))
    report = learner.tell(u, "better" if u @ w > u0 @ w else "worse")
    assert set(report) == {"ess", "rejuvenated", "degenerate"}
    assert 1.0 <= learner.ess <= small["particles"]
    # "can't tell" informs the posterior by default (cant_tell = 1/2): an update report
    cant = learner.tell(learner.features(mdp.sample(learner.ask(), 300, 2)), "cant_tell")
    assert set(cant) == {"ess", "rejuvenated", "degenerate"}
    assert (learner.n_demonstrations, learner.n_judgments) == (3, 1)
    assert learner.verdicts[1] == "cant_tell"
    assert learner.best_policy().shape == (25,)
    assert learner.posterior_mean().shape == (25,)
    # with cant_tell = 0 it is recorded and carries nothing
    quiet = ibps.Learner(mdp, seed=5, cant_tell=0.0, **small)
    quiet.tell(u0)
    assert quiet.tell(quiet.features(mdp.sample(quiet.ask(), 300, 2)), "cant_tell") is None


def test_a_noiseless_teacher_teaches_the_grid_world(small):
    mdp, w = ibps.Mdp.gridworld(), ibps.gridworld_utility()
    optimum = mdp.expected_features(mdp.optimal_policy(w)) @ w
    # With these small settings (300 particles, 4 restarts) an answer after 20 judgments is
    # either optimal or a near miss at 0.55 of the optimum: judged over four seeds.
    befores, scores, cosines = [], [], []
    for seed in range(4):
        learner = ibps.Learner(mdp, seed=seed, **small)
        befores.append(learner.expected_features(learner.best_policy()) @ w / optimum)
        teach(learner, mdp, w, 20)
        assert learner.n_judgments == 20
        scores.append(learner.expected_features(learner.best_policy()) @ w / optimum)
        mean = learner.posterior_mean()
        cosines.append(mean @ w / np.linalg.norm(mean) / np.linalg.norm(w))
    assert np.mean(scores) > 0.65 and np.mean(scores) > np.mean(befores), (befores, scores)
    # the belief points towards the teacher's utility
    assert np.mean(cosines) > 0.3, cosines


def test_same_seed_same_learner(small):
    mdp, w = ibps.Mdp.gridworld(), ibps.gridworld_utility()
    a, b = ibps.Learner(mdp, seed=9, **small), ibps.Learner(mdp, seed=9, **small)
    teach(a, mdp, w, 5)
    teach(b, mdp, w, 5)
    np.testing.assert_array_equal(a.posterior_mean(), b.posterior_mean())
    np.testing.assert_array_equal(a.ask(), b.ask())
    c = ibps.Learner(mdp, seed=10, **small)
    teach(c, mdp, w, 5)
    assert not np.array_equal(a.posterior_mean(), c.posterior_mean())


def test_undo_returns_to_the_learner_before_the_last_verdict(small):
    mdp, w = ibps.Mdp.gridworld(), ibps.gridworld_utility()
    learner = ibps.Learner(mdp, seed=4, **small)
    teach(learner, mdp, w, 4)
    mean, ask, n = learner.posterior_mean(), learner.ask(), learner.n_judgments
    u = learner.features(mdp.sample(ask, 300, 99))
    learner.tell(u, "better")
    assert learner.n_judgments == n + 1
    assert not np.array_equal(learner.posterior_mean(), mean)
    learner.undo()
    assert learner.n_judgments == n
    np.testing.assert_array_equal(learner.posterior_mean(), mean)
    np.testing.assert_array_equal(learner.ask(), ask)


def test_settings_are_keywords(small):
    mdp = ibps.Mdp.gridworld()
    learner = ibps.Learner(
        mdp, seed=1, agent_noise="logistic:0.05", strategy="thompson", rejuvenate=False,
        gamma=0.9, horizon=50, normalize=False, **small,
    )
    s = learner.settings
    assert s["agent_noise"] == "logistic:0.05"
    assert s["strategy"] == "thompson"
    assert (s["rejuvenate"], s["gamma"], s["horizon"], s["normalize"]) == (False, 0.9, 50, False)
    assert s["particles"] == small["particles"]
    # MODEL:learn learns the noise parameter under the command's default prior range.
    learnt = ibps.Learner(mdp, agent_noise="ridge-integrated:learn", cant_tell=0.3, **small).settings
    assert learnt["competence_prior"] == [0.0625, 2.0] and learnt["cant_tell"] == 0.3
    ranged = ibps.Learner(mdp, agent_noise="ridge-integrated:learn", competence_prior=[0.1, 1.0], **small)
    assert ranged.settings["competence_prior"] == [0.1, 1.0]
    # The defaults are made for people; the paper's are a preset.
    d = ibps.Learner(mdp).settings
    assert d["competence_prior"] is None and d["agent_noise"] == "ridge-integrated:0.25"
    assert (d["particles"], d["thin"], d["restarts"], d["horizon"]) == (1000, 50, 20, 300)
    assert (d["proposal"], d["sampler"], d["cant_tell"]) == ("paper", "scalar", 0.5)
    p = ibps.Learner(mdp, preset="paper").settings
    assert (p["particles"], p["thin"], p["restarts"], p["cant_tell"]) == (10000, 500, 50, 0.0)


def test_a_lapse_is_a_keyword_and_one_out_of_range_is_refused(small):
    mdp = ibps.Mdp.gridworld()
    assert ibps.Learner(mdp, **small).settings["lapse"] == 0.0
    learner = ibps.Learner(mdp, seed=2, lapse=0.05, **small)
    assert learner.settings["lapse"] == 0.05
    # the settings rebuild the same learner
    assert ibps.Learner(mdp, seed=2, **learner.settings).settings == learner.settings
    learner.tell(learner.features(mdp.sample(learner.ask(), 300, 1)), None)
    report = learner.tell(learner.features(mdp.sample(learner.ask(), 300, 2)), "worse")
    assert report is not None and not report["degenerate"]
    for bad in (1.0, -0.1):
        with pytest.raises(ValueError, match="lapse"):
            ibps.Learner(mdp, lapse=bad, **small)


def test_the_adapted_proposal_is_a_keyword_for_both_samplers(small):
    mdp = ibps.Mdp.gridworld()
    learner = ibps.Learner(mdp, seed=1, proposal="adaptive", **small)
    assert learner.settings["proposal"] == "adaptive"
    teach(learner, mdp, ibps.gridworld_utility(), 3)
    assert learner.n_judgments == 3 and np.isfinite(learner.posterior_mean()).all()
    lanes = ibps.Learner(mdp, seed=1, proposal="adaptive", sampler="lanes", **small)
    teach(lanes, mdp, ibps.gridworld_utility(), 3)
    assert lanes.n_judgments == 3 and np.isfinite(lanes.posterior_mean()).all()
    with pytest.raises(ValueError, match="adaptive"):
        ibps.Learner(mdp, proposal="wide", **small)


def test_every_setting_is_in_the_type_stubs():
    import ast
    import pathlib

    stub = pathlib.Path(ibps.__file__).with_name("_ibps.pyi")
    tree = ast.parse(stub.read_text())
    names = set(ibps.Learner.setting_names())

    def kwonly(fn):
        return {a.arg for a in fn.args.kwonlyargs}

    learner_init = next(
        f for c in tree.body if isinstance(c, ast.ClassDef) and c.name == "Learner"
        for f in c.body if isinstance(f, ast.FunctionDef) and f.name == "__init__"
    )
    # `preset` picks the settings the other keywords override; it is not one itself
    assert "preset" in kwonly(learner_init)
    assert kwonly(learner_init) - {"seed", "preset"} == names
    run = next(f for f in tree.body if isinstance(f, ast.FunctionDef) and f.name == "run")
    assert names <= kwonly(run)


def test_the_type_stubs_defaults_are_the_engines():
    import ast
    import pathlib

    stub = pathlib.Path(ibps.__file__).with_name("_ibps.pyi")
    tree = ast.parse(stub.read_text())
    engine = ibps.Learner(ibps.Mdp.gridworld()).settings

    def defaults(fn):
        return {
            a.arg: ast.literal_eval(d)
            for a, d in zip(fn.args.kwonlyargs, fn.args.kw_defaults)
            if a.arg in engine
        }

    learner_init = next(
        f for c in tree.body if isinstance(c, ast.ClassDef) and c.name == "Learner"
        for f in c.body if isinstance(f, ast.FunctionDef) and f.name == "__init__"
    )
    run = next(f for f in tree.body if isinstance(f, ast.FunctionDef) and f.name == "run")
    # `gamma=None` is fitted to the horizon: max(0.95, 1 - 2/H)
    fitted = defaults(learner_init)
    assert fitted.pop("gamma") is None
    assert engine["gamma"] == max(0.95, 1 - 1 / engine["horizon"])
    assert fitted == {k: v for k, v in engine.items() if k != "gamma"}
    # `ibps.run`'s simulated expert never says "can't tell": its default is fitted to it (0)
    ran = defaults(run)
    assert ran.pop("cant_tell") is None and ran.pop("gamma") is None
    assert ran == {k: v for k, v in engine.items() if k not in ("cant_tell", "gamma")}


def test_the_defaults_are_made_for_people_and_the_paper_is_a_preset():
    mdp = ibps.Mdp.gridworld()
    people = ibps.Learner(mdp).settings
    assert (people["particles"], people["cant_tell"], people["no_dead_ends"]) == (1000, 0.5, True)
    paper = ibps.Learner(mdp, preset="paper").settings
    assert (paper["particles"], paper["thin"], paper["restarts"]) == (10000, 500, 50)
    assert (paper["cant_tell"], paper["no_dead_ends"], paper["rejuvenation"]) == (0.0, False, "paper")
    # after "can't tell" the newer is the best so far, but in the paper's loop
    assert (people["cant_tell_newer"], paper["cant_tell_newer"]) == (True, False)
    kept = ibps.Learner(mdp, cant_tell_newer=False, seed=3)
    newer = ibps.Learner(mdp, seed=3)
    for learner in (kept, newer):
        learner.tell(learner.features([12, 13, 14]), None)
        learner.tell(learner.features([12, 7, 2]), "cant_tell")
    assert list(kept.u_best) == list(kept.features([12, 13, 14]))
    assert list(newer.u_best) == list(newer.features([12, 7, 2]))
    # a model without a threshold has no three-answer form: the default "can't tell" gives way
    assert ibps.Learner(mdp, agent_noise="logistic:0.05").settings["cant_tell"] == 0.0
    with pytest.raises(ValueError, match="threshold"):
        ibps.Learner(mdp, agent_noise="logistic:0.05", cant_tell=0.5)


def test_help_shows_the_api():
    for obj in [ibps, ibps.Mdp, ibps.Mdp.load, ibps.Mdp.from_gymnasium, ibps.Learner,
                ibps.Learner.tell, ibps.run, ibps.read_results]:
        assert obj.__doc__ and len(obj.__doc__) > 20, obj


def test_the_paper_preset_is_the_papers_chain_and_keywords_override_it(small):
    mdp = ibps.Mdp.gridworld()
    assert ibps.Learner(mdp, **small).settings["rejuvenation"] == "resample-move"
    paper = ibps.Learner(mdp, preset="paper", **small).settings
    assert paper["rejuvenation"] == "paper"
    assert paper["particles"] == small["particles"]
    over = ibps.Learner(mdp, preset="paper", rejuvenation="resample-move", **small).settings
    assert over["rejuvenation"] == "resample-move"
    # resample-move's ellipses: mixed by default, fitted under the paper preset, as given otherwise
    assert ibps.Learner(mdp, **small).settings["ellipses"] == "mixed"
    assert over["ellipses"] == "fitted"
    fitted = ibps.Learner(mdp, ellipses="fitted", **small)
    assert fitted.settings["ellipses"] == "fitted"
    # the settings the learner reports build the same learner again
    assert ibps.Learner(mdp, **fitted.settings).settings == fitted.settings
    with pytest.raises(ValueError, match="fitted"):
        ibps.Learner(mdp, ellipses="wide", **small)
    with pytest.raises(ValueError, match="unknown preset"):
        ibps.Learner(mdp, preset="fast")
