//! Feature candidates (docs/algorithm.md §5): the selection also scores a policy heading for
//! each feature. Off in both presets; a file without the field means off.

use ibps::mdp::{Behaviour, sample_trajectory};
use ibps::rng::{role, stream};
use ibps::select::{avoided, select_avoiding};
use ibps::{GridWorld, Learner, Settings, Verdict};

fn settings(feature_candidates: bool) -> Settings {
    let mut s = Settings::default();
    s.posterior.particles = 300;
    s.posterior.thin = 10;
    s.select.restarts = 5;
    s.select.samples = 2;
    s.select.horizon = 40;
    s.select.feature_candidates = feature_candidates;
    s
}

#[test]
fn feature_candidates_are_off_in_the_presets_and_absent_from_their_files() {
    const {
        assert!(
            !Settings::PAPER.select.feature_candidates
                && !Settings::DEFAULT.select.feature_candidates
        )
    };
    for preset in [Settings::PAPER, Settings::DEFAULT] {
        let json = serde_json::to_value(preset).unwrap();
        assert!(json.get("feature_candidates").is_none(), "{json}");
        let back: Settings = serde_json::from_value(json).unwrap();
        assert_eq!(back, preset);
    }
    let mut json = serde_json::to_value(Settings::DEFAULT).unwrap();
    json["feature_candidates"] = true.into();
    let on: Settings = serde_json::from_value(json).unwrap();
    assert!(on.select.feature_candidates);
    assert_eq!(
        serde_json::to_value(on).unwrap()["feature_candidates"],
        serde_json::Value::Bool(true)
    );
}

#[test]
fn feature_candidates_widen_the_search_avoid_dead_ends_and_replay_exactly() {
    let world = GridWorld::paper();
    let mdp = world.build().unwrap();
    let seed = 11;
    let mut on = Learner::new(mdp.clone(), settings(true), seed).unwrap();
    let mut rng = stream(seed, &[role::WORLD]);
    let first = sample_trajectory(&mdp, &Behaviour::UniformRandom, 40, &mut rng);
    on.tell(&on.features(&first).unwrap(), None).unwrap();
    let mut wider = 0;
    for k in 0..6 {
        let a = on.selection().unwrap().unwrap();
        // the selection without feature candidates, from the same random numbers
        let s = on.settings();
        let b = select_avoiding(
            s.strategy,
            &mdp,
            on.posterior(),
            on.u_best().unwrap(),
            &s.select,
            &on.dead_ends(),
            &mut stream(seed, &[role::SELECT, on.n_demonstrations() as u64, 0]),
        )
        .unwrap();
        // the search without feature candidates is the start of the one with them
        assert_eq!(a.candidates[..b.candidates.len()], b.candidates[..]);
        assert!(a.score >= b.score);
        wider += usize::from(a.candidates.len() > b.candidates.len());
        let chosen = a.candidates.iter().find(|c| c.policy == a.policy).unwrap();
        assert!(
            !avoided(&chosen.u_bar, &on.dead_ends()),
            "a dead end at {k}"
        );
        assert_eq!(on.ask().unwrap(), Behaviour::Policy(a.policy.clone()));
        let states = sample_trajectory(&mdp, &Behaviour::Policy(a.policy), 40, &mut rng);
        let verdict = [Verdict::Better, Verdict::CantTell, Verdict::Worse][k % 3];
        on.tell(&on.features(&states).unwrap(), Some(verdict))
            .unwrap();
    }
    assert!(wider > 0, "the feature candidates never added a policy");
    let again = Learner::replay(mdp, settings(true), seed, &on.history()).unwrap();
    assert_eq!(again.posterior_mean(), on.posterior_mean());
    assert_eq!(again.ask().unwrap(), on.ask().unwrap());
}
