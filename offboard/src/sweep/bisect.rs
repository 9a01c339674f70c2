//! The stability boundary along beta: the bracket between the last converged value and the
//! first non-converged one, and the points that narrow it. Pure; the same function reads the
//! built-in runner's results and a `--collect`ed folder, so both report the same boundary.

use super::classify::Class;
use serde::{Deserialize, Serialize};

/// Last converged value below the first non-converged one (either may be missing: the whole
/// range converged, or nothing did).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Bracket {
    /// Largest value that converged.
    pub last_converged: Option<f64>,
    /// Smallest value above it that did not.
    pub first_non_converged: Option<f64>,
}

impl Bracket {
    /// The estimate: the middle of the bracket (None while it is open on a side).
    pub fn boundary(&self) -> Option<f64> {
        Some((self.last_converged? + self.first_non_converged?) / 2.0)
    }

    /// Relative width (hi - lo) / lo; infinite while open.
    pub fn relative_width(&self) -> f64 {
        match (self.last_converged, self.first_non_converged) {
            (Some(lo), Some(hi)) if lo > 0.0 => (hi - lo) / lo,
            _ => f64::INFINITY,
        }
    }
}

/// The bracket from (value, class) results in any order: the smallest non-converged value,
/// and the largest converged value below it. Repeated values: a value counts as converged only
/// if every repeat converged.
pub fn bracket(results: &[(f64, Class)]) -> Bracket {
    let bad = |v: f64| {
        results
            .iter()
            .any(|&(x, c)| x == v && c != Class::Converged)
    };
    let first_non_converged = results
        .iter()
        .map(|r| r.0)
        .filter(|&v| bad(v))
        .min_by(f64::total_cmp);
    let last_converged = results
        .iter()
        .map(|r| r.0)
        .filter(|&v| !bad(v) && first_non_converged.is_none_or(|hi| v < hi))
        .max_by(f64::total_cmp);
    Bracket {
        last_converged,
        first_non_converged,
    }
}

/// `count` values splitting a closed bracket into count + 1 equal parts (none for an open one).
pub fn interior(b: &Bracket, count: usize) -> Vec<f64> {
    match (b.last_converged, b.first_non_converged) {
        (Some(lo), Some(hi)) => (1..=count)
            .map(|k| lo + (hi - lo) * k as f64 / (count + 1) as f64)
            .collect(),
        _ => Vec::new(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use Class::*;

    #[test]
    fn bracket_of_a_monotone_map() {
        let r = [
            (3.0, Diverged),
            (1.0, Converged),
            (2.0, Converged),
            (2.5, LimitCycle),
            (4.0, Aborted),
        ];
        let b = bracket(&r);
        assert_eq!(
            b,
            Bracket {
                last_converged: Some(2.0),
                first_non_converged: Some(2.5)
            }
        );
        assert_eq!(b.boundary(), Some(2.25));
        assert!((b.relative_width() - 0.25).abs() < 1e-15);
        assert_eq!(interior(&b, 1), vec![2.25]);
    }

    #[test]
    fn open_brackets() {
        assert_eq!(
            bracket(&[(1.0, Converged), (2.0, Converged)]).first_non_converged,
            None
        );
        let b = bracket(&[(1.0, Diverged)]);
        assert_eq!(b.last_converged, None);
        assert!(interior(&b, 3).is_empty());
        assert_eq!(b.boundary(), None);
    }

    #[test]
    fn a_converged_island_above_the_first_failure_is_not_the_boundary() {
        let b = bracket(&[(1.0, Converged), (2.0, LimitCycle), (3.0, Converged)]);
        assert_eq!(
            (b.last_converged, b.first_non_converged),
            (Some(1.0), Some(2.0))
        );
    }

    #[test]
    fn a_repeat_that_failed_makes_the_value_non_converged() {
        let b = bracket(&[
            (1.0, Converged),
            (2.0, Converged),
            (2.0, Aborted),
            (3.0, Diverged),
        ]);
        assert_eq!(
            (b.last_converged, b.first_non_converged),
            (Some(1.0), Some(2.0))
        );
    }

    /// Bisection against a known step converges onto it within the tolerance.
    #[test]
    fn narrowing_finds_a_known_threshold() {
        let truth = 30.43;
        let class = |v: f64| if v < truth { Converged } else { Diverged };
        let mut r: Vec<(f64, Class)> = [10.0, 20.0, 40.0, 80.0]
            .iter()
            .map(|&v| (v, class(v)))
            .collect();
        while bracket(&r).relative_width() > 1e-3 {
            for v in interior(&bracket(&r), 2) {
                r.push((v, class(v)));
            }
        }
        let b = bracket(&r).boundary().unwrap();
        assert!((b / truth - 1.0).abs() < 1e-3, "{b}");
    }
}
