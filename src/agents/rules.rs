//! The range rules a configuration is checked against before anything is allocated: one
//! [`Rule`] per key, built by one line of a section's `rules`, and the first broken one becomes
//! the error (`key = value: must be rule`).

use std::fmt::Display;

/// Upper bounds of the sizes a configuration may ask for: far above any published setting, low
/// enough that a typo fails here instead of in an allocation of terabytes.
pub const MAX_BATCH: usize = 65_536;
pub const MAX_WIDTH: usize = 8_192;
pub const MAX_LAYERS: usize = 16;
pub const MAX_UPDATES: u64 = 100_000_000;
pub const MAX_EPISODES: usize = 100_000;
pub const MAX_SKILL_DIM: usize = 4_096;
pub const MAX_ROLLOUT_LENGTH: usize = 100;
pub const MAX_WAY_STEPS: usize = 100_000;
pub const MAX_ENSEMBLE: usize = 64;
pub const MAX_ROLLOUT_ROWS: usize = 50_000_000;
/// Goal columns a `goal_dims` may select (0 is the whole goal).
pub const MAX_GOAL_DIMS: usize = 64;

/// One key's check: whether it holds, the rule in words and the value as given.
#[derive(Debug, Clone, PartialEq)]
pub struct Rule {
    pub key: &'static str,
    pub holds: bool,
    pub rule: String,
    pub value: String,
}

/// Any rule: `holds`, said as `rule`, for `value`.
pub fn rule(key: &'static str, holds: bool, rule: impl Into<String>, value: impl Display) -> Rule {
    Rule {
        key,
        holds,
        rule: rule.into(),
        value: value.to_string(),
    }
}

/// An integer from `lo` to `hi`.
pub fn between<T: PartialOrd + Display + Copy>(key: &'static str, v: T, lo: T, hi: T) -> Rule {
    rule(key, lo <= v && v <= hi, format!("{lo} to {hi}"), v)
}

/// A probability or fraction, `[0, 1]`.
pub fn unit(key: &'static str, x: f64) -> Rule {
    rule(key, (0.0..=1.0).contains(&x), "in [0, 1]", x)
}

/// An expectile, `(0, 1)`.
pub fn open_unit(key: &'static str, x: f64) -> Rule {
    rule(key, x > 0.0 && x < 1.0, "in (0, 1)", x)
}

/// A discount or a learning rate, `(0, 1]`.
pub fn positive_unit(key: &'static str, x: f64) -> Rule {
    rule(key, x > 0.0 && x <= 1.0, "in (0, 1]", x)
}

/// A weight or an inverse temperature: finite and at least 0.
pub fn non_negative(key: &'static str, x: f64) -> Rule {
    rule(key, x >= 0.0 && x.is_finite(), "finite and at least 0", x)
}

/// Hidden widths: 1 to [`MAX_LAYERS`] layers of 1 to [`MAX_WIDTH`] units.
pub fn widths(key: &'static str, w: &[usize]) -> Rule {
    let holds =
        !w.is_empty() && w.len() <= MAX_LAYERS && w.iter().all(|&n| (1..=MAX_WIDTH).contains(&n));
    rule(
        key,
        holds,
        format!("1 to {MAX_LAYERS} layers of 1 to {MAX_WIDTH} units"),
        format!("{w:?}"),
    )
}

/// A `goal_dims`: 0 for the whole goal, else a column count.
pub fn goal_dims(key: &'static str, n: usize) -> Rule {
    rule(
        key,
        n <= MAX_GOAL_DIMS,
        format!("0 (the whole goal) or a column count up to {MAX_GOAL_DIMS}"),
        n,
    )
}

/// The first rule that does not hold, as the error a user reads.
pub fn first_broken(rules: impl IntoIterator<Item = Rule>) -> Result<(), String> {
    match rules.into_iter().find(|r| !r.holds) {
        Some(r) => Err(format!("{} = {}: must be {}", r.key, r.value, r.rule)),
        None => Ok(()),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_first_broken_rule_names_its_key_value_and_range() {
        let rules = [
            between("a", 3usize, 1, 4),
            unit("b", 1.5),
            open_unit("c", 1.0),
        ];
        assert_eq!(
            first_broken(rules).unwrap_err(),
            "b = 1.5: must be in [0, 1]"
        );
        assert!(first_broken([positive_unit("d", 1.0), non_negative("e", 0.0)]).is_ok());
        assert!(!non_negative("f", f64::INFINITY).holds);
        assert!(!widths("g", &[]).holds && !widths("g", &[0]).holds && widths("g", &[8]).holds);
        assert!(!goal_dims("h", MAX_GOAL_DIMS + 1).holds && goal_dims("h", 0).holds);
    }
}
