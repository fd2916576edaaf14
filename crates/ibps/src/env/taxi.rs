//! A Taxi world of 500 states with five hand-written features, written from the well-known rules
//! of the Taxi task (Dietterich's MAXQ paper): a 5 x 5 grid with walls, four landmarks R, G, Y, B;
//! the passenger waits at one landmark, or rides in the taxi, and wants to go to another.
//!
//! States `((row * 5 + col) * 5 + passenger) * 4 + destination`, `passenger` in 0..4 a landmark
//! or 4 in the taxi: 25 x 5 x 4 = 500. Actions south, north, east, west, pickup, dropoff, all
//! deterministic: a move into a wall or off the grid stays; pickup at the passenger's landmark
//! takes them in, elsewhere does nothing; dropoff with the passenger in the taxi at a landmark
//! leaves them there. A passenger at their destination is delivered: that state is terminal
//! (every action stays). The start is uniform over the taxi's 25 cells and the 12 (passenger,
//! destination) pairs of distinct landmarks.
//!
//! Features (not one-hot; several can be 1 at once), in order:
//! `delivered`, `in_taxi`, `waiting_with_taxi` (the passenger waits where the taxi is),
//! `in_taxi_at_destination`, `waiting` (the passenger waits at a landmark, undelivered).

use crate::error::Result;
use crate::mdp::{Layout, Mdp};

/// The landmarks R, G, Y, B as `(row, col)`.
pub const LANDMARKS: [(usize, usize); 4] = [(0, 0), (0, 4), (4, 0), (4, 3)];
/// Action names, in index order.
pub const ACTIONS: [&str; 6] = ["south", "north", "east", "west", "pickup", "dropoff"];
/// Feature names, in index order.
pub const FEATURES: [&str; 5] = [
    "delivered",
    "in_taxi",
    "waiting_with_taxi",
    "in_taxi_at_destination",
    "waiting",
];

/// Whether a wall separates `(row, col)` from `(row, col + 1)`.
fn wall_east(row: usize, col: usize) -> bool {
    matches!(
        (row, col),
        (0, 1) | (1, 1) | (3, 0) | (4, 0) | (3, 2) | (4, 2)
    )
}

/// The state index.
pub fn state(row: usize, col: usize, passenger: usize, destination: usize) -> usize {
    ((row * 5 + col) * 5 + passenger) * 4 + destination
}

/// `(row, col, passenger, destination)` of a state.
pub fn decode(s: usize) -> (usize, usize, usize, usize) {
    let destination = s % 4;
    let passenger = (s / 4) % 5;
    let cell = s / 20;
    (cell / 5, cell % 5, passenger, destination)
}

/// The feature row of a state.
pub fn features(s: usize) -> Vec<f64> {
    let (r, c, p, d) = decode(s);
    let delivered = p == d;
    let in_taxi = p == 4;
    let waiting = p < 4 && !delivered;
    let f = |b: bool| if b { 1.0 } else { 0.0 };
    vec![
        f(delivered),
        f(in_taxi),
        f(waiting && LANDMARKS[p] == (r, c)),
        f(in_taxi && LANDMARKS[d] == (r, c)),
        f(waiting),
    ]
}

/// The next state of `s` under action `a`.
fn step(s: usize, a: usize) -> usize {
    let (r, c, p, d) = decode(s);
    if p == d {
        return s;
    }
    match a {
        0 => state((r + 1).min(4), c, p, d),
        1 => state(r.saturating_sub(1), c, p, d),
        2 if c < 4 && !wall_east(r, c) => state(r, c + 1, p, d),
        3 if c > 0 && !wall_east(r, c - 1) => state(r, c - 1, p, d),
        4 if p < 4 && LANDMARKS[p] == (r, c) => state(r, c, 4, d),
        5 if p == 4 => match LANDMARKS.iter().position(|&l| l == (r, c)) {
            Some(k) => state(r, c, k, d),
            None => s,
        },
        _ => s,
    }
}

/// The Taxi MDP with its five features.
///
/// # Errors
/// None expected (the model is valid by construction); errors of [`Mdp::new`] otherwise.
pub fn taxi() -> Result<Mdp> {
    let n = 500;
    let transitions: Vec<Vec<Vec<(usize, f64)>>> = (0..n)
        .map(|s| (0..6).map(|a| vec![(step(s, a), 1.0)]).collect())
        .collect();
    let starts: Vec<usize> = (0..n)
        .filter(|&s| {
            let (_, _, p, d) = decode(s);
            p < 4 && p != d
        })
        .collect();
    let start: Vec<(usize, f64)> = starts
        .iter()
        .map(|&s| (s, 1.0 / starts.len() as f64))
        .collect();
    let rows: Vec<Vec<f64>> = (0..n).map(features).collect();
    let names = (0..n)
        .map(|s| {
            let (r, c, p, d) = decode(s);
            let at = |k: usize| ["R", "G", "Y", "B", "taxi"][k];
            format!("taxi ({r}, {c}), passenger {}, to {}", at(p), at(d))
        })
        .collect();
    Mdp::new(n, 6, &transitions, &start)?
        .with_name("taxi")
        .with_names(
            Some(names),
            Some(ACTIONS.iter().map(|a| a.to_string()).collect()),
        )?
        .with_features(&rows)?
        .with_layout(Layout {
            rows: 5,
            cols: 5,
            cells: (0..n).map(|s| (decode(s).0, decode(s).1)).collect(),
        })
}

/// The teacher's true utility for the study: delivering matters most, carrying the passenger
/// a little, a passenger left waiting counts against (unit-normalised).
pub fn true_utility() -> Vec<f64> {
    let w = [1.0, 0.2, 0.05, 0.3, -0.3];
    let n = crate::sphere::norm(&w);
    w.iter().map(|x| x / n).collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mdp::{PiOptions, Policy, expected_features, policy_iteration};

    #[test]
    fn taxi_has_500_states_the_rules_and_delivers_under_its_optimal_policy() {
        let m = taxi().unwrap();
        assert_eq!((m.n_states(), m.n_actions(), m.dim()), (500, 6, 5));
        assert_eq!(m.start().len(), 300);
        assert_eq!(
            m.terminal_states().len(),
            100,
            "25 cells x 4 delivered pairs"
        );
        // walls: east from (0, 1) is blocked, east from (2, 1) is not
        assert_eq!(step(state(0, 1, 0, 1), 2), state(0, 1, 0, 1));
        assert_eq!(step(state(2, 1, 0, 1), 2), state(2, 2, 0, 1));
        // pickup at R, drop at G delivers
        assert_eq!(step(state(0, 0, 0, 1), 4), state(0, 0, 4, 1));
        assert_eq!(step(state(0, 4, 4, 1), 5), state(0, 4, 1, 1));
        let w = true_utility();
        let opts = PiOptions::default();
        let pi = policy_iteration(&m, &m.reward(&w).unwrap(), &opts).unwrap();
        let u = expected_features(&m, &pi, 0.95, 300, true);
        assert!(u[0] > 0.5, "delivers most of the time: {u:?}");
        let stay = expected_features(&m, &Policy(vec![4; 500]), 0.95, 300, true);
        let dot = |a: &[f64]| a.iter().zip(&w).map(|(x, y)| x * y).sum::<f64>();
        assert!(dot(&u) > dot(&stay));
    }
}
