//! When things happen is data: HOOMD-style triggers, evaluated on the global step count.
//!
//! Semantics, fixed once for every writer and probe: a step of the schedule runs the forces and
//! the integrator, then advances the step count `t` by one, then runs the observers and writers,
//! which fire when their trigger is true for the new `t`. Before the first step, the observers and
//! writers are also run once at `t = 0` (the initial configuration), so `Periodic(period: 100)`
//! over a 500-step run fires at 0, 100, ..., 500.

use serde::{Deserialize, Serialize};

/// A condition on the global step `t`.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum Trigger {
    /// True when `t >= phase` and `(t - phase) % period == 0`.
    Periodic {
        /// Steps between firings (>= 1).
        period: u64,
        /// First step at which it fires.
        #[serde(default)]
        phase: u64,
    },
    /// True at exactly these steps.
    At(Vec<u64>),
    /// True when `t < step`.
    Before(u64),
    /// True when `t > step`.
    After(u64),
    /// True when every inner trigger is true.
    And(Vec<Trigger>),
    /// True when any inner trigger is true.
    Or(Vec<Trigger>),
    /// True when the inner trigger is false.
    Not(Box<Trigger>),
    /// Always true.
    Always,
    /// Never true.
    Never,
}

impl Trigger {
    /// A periodic trigger with phase 0.
    #[must_use]
    pub fn every(period: u64) -> Self {
        Self::Periodic { period, phase: 0 }
    }

    /// Whether the trigger fires at step `t`.
    #[must_use]
    pub fn fires(&self, t: u64) -> bool {
        match self {
            Self::Periodic { period, phase } => t >= *phase && (t - phase).is_multiple_of(*period),
            Self::At(steps) => steps.contains(&t),
            Self::Before(s) => t < *s,
            Self::After(s) => t > *s,
            Self::And(all) => all.iter().all(|x| x.fires(t)),
            Self::Or(any) => any.iter().any(|x| x.fires(t)),
            Self::Not(x) => !x.fires(t),
            Self::Always => true,
            Self::Never => false,
        }
    }

    /// Checks the trigger's own values.
    ///
    /// # Errors
    /// A period of zero anywhere in the trigger.
    pub fn validate(&self) -> Result<(), TriggerError> {
        match self {
            Self::Periodic { period: 0, .. } => Err(TriggerError::ZeroPeriod),
            Self::And(v) | Self::Or(v) => v.iter().try_for_each(Self::validate),
            Self::Not(x) => x.validate(),
            _ => Ok(()),
        }
    }
}

/// A trigger that can never be valid.
#[derive(Clone, Copy, Debug, PartialEq, Eq, thiserror::Error)]
pub enum TriggerError {
    /// `Periodic(period: 0)`.
    #[error("a Periodic trigger needs period >= 1")]
    ZeroPeriod,
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn periodic_with_phase_and_combinators() {
        let p = Trigger::Periodic {
            period: 100,
            phase: 50,
        };
        let fired: Vec<u64> = (0..=400).filter(|&t| p.fires(t)).collect();
        assert_eq!(fired, vec![50, 150, 250, 350]);
        let every = Trigger::every(100);
        assert_eq!((0..=500).filter(|&t| every.fires(t)).count(), 6);
        let window = Trigger::And(vec![
            Trigger::every(10),
            Trigger::After(20),
            Trigger::Before(60),
        ]);
        let fired: Vec<u64> = (0..100).filter(|&t| window.fires(t)).collect();
        assert_eq!(fired, vec![30, 40, 50]);
        assert!(Trigger::Not(Box::new(Trigger::Never)).fires(3));
        assert!(Trigger::Or(vec![Trigger::At(vec![7]), Trigger::Never]).fires(7));
        assert!(Trigger::every(0).validate().is_err());
    }
}
