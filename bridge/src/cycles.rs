//! Pairs each planning cycle's audit with its plan for a remote subscriber,
//! by a key both carry: the sequence number of the state the cycle planned
//! from (`PlanMsg::source_state_sequence`, `AuditRecord::state_sequence`;
//! not the cycle, which in real time is one ahead in the plan). The two
//! travel on different keys, which Zenoh does not order against
//! each other (the bridge drains its iceoryx2 services in whatever order
//! they wake it), so either may come first.

use std::collections::VecDeque;

/// Plans remembered for an audit that arrives after a later cycle's plan.
const RECENT_PLANS: usize = 4;

/// A cycle ready to report: its audit, what came with it (`C`), and the
/// planned peak slip, if its plan came.
#[derive(Debug, Clone, PartialEq)]
pub struct Cycle<A, C> {
    pub audit: A,
    pub context: C,
    pub planned_peak_slip_deg: Option<f64>,
}

/// An audit waits for its plan until the next audit (or the end); plans
/// are kept for a few cycles.
#[derive(Debug)]
pub struct CyclePairing<A, C> {
    recent_plans: VecDeque<(u64, f64)>,
    waiting: Option<(u64, A, C)>,
}

impl<A, C> Default for CyclePairing<A, C> {
    fn default() -> Self {
        Self {
            recent_plans: VecDeque::with_capacity(RECENT_PLANS),
            waiting: None,
        }
    }
}

impl<A, C> CyclePairing<A, C> {
    /// A plan with pairing key `cycle` arrived: the waiting audit with that
    /// key, if any, is ready.
    pub fn plan(&mut self, cycle: u64, peak_slip_deg: f64) -> Option<Cycle<A, C>> {
        if self.recent_plans.len() == RECENT_PLANS {
            self.recent_plans.pop_front();
        }
        self.recent_plans.push_back((cycle, peak_slip_deg));
        if self.waiting.as_ref().is_some_and(|(c, _, _)| *c == cycle) {
            let (_, audit, context) = self.waiting.take()?;
            return Some(Cycle {
                audit,
                context,
                planned_peak_slip_deg: Some(peak_slip_deg),
            });
        }
        None
    }

    /// An audit with pairing key `cycle` arrived: the earlier waiting one
    /// (its plan never came), then this one if its plan is here; otherwise
    /// it waits.
    pub fn audit(&mut self, cycle: u64, audit: A, context: C) -> Vec<Cycle<A, C>> {
        let mut ready: Vec<Cycle<A, C>> = self.finish().into_iter().collect();
        match self.recent_plans.iter().rev().find(|(c, _)| *c == cycle) {
            Some(&(_, peak)) => ready.push(Cycle {
                audit,
                context,
                planned_peak_slip_deg: Some(peak),
            }),
            None => self.waiting = Some((cycle, audit, context)),
        }
        ready
    }

    /// The waiting audit, reported without its plan (the stream ended).
    pub fn finish(&mut self) -> Option<Cycle<A, C>> {
        self.waiting.take().map(|(_, audit, context)| Cycle {
            audit,
            context,
            planned_peak_slip_deg: None,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn peaks(cycles: &[Cycle<&'static str, ()>]) -> Vec<(&'static str, Option<f64>)> {
        cycles
            .iter()
            .map(|c| (c.audit, c.planned_peak_slip_deg))
            .collect()
    }

    #[test]
    fn plan_then_audit_pairs_at_once() {
        let mut pairing = CyclePairing::default();
        assert!(pairing.plan(3, 2.5).is_none());
        assert_eq!(peaks(&pairing.audit(3, "a3", ())), [("a3", Some(2.5))]);
        assert!(pairing.finish().is_none());
    }

    #[test]
    fn audit_before_its_plan_waits_for_it() {
        let mut pairing = CyclePairing::default();
        assert!(pairing.audit(3, "a3", ()).is_empty());
        let ready = pairing.plan(3, 2.5).expect("the waiting audit");
        assert_eq!(
            (ready.audit, ready.planned_peak_slip_deg),
            ("a3", Some(2.5))
        );
    }

    #[test]
    fn a_later_plan_first_still_pairs_each_cycle_with_its_own() {
        let mut pairing = CyclePairing::default();
        assert!(pairing.plan(3, 2.5).is_none());
        assert!(pairing.plan(4, 2.4).is_none());
        assert_eq!(peaks(&pairing.audit(3, "a3", ())), [("a3", Some(2.5))]);
        assert_eq!(peaks(&pairing.audit(4, "a4", ())), [("a4", Some(2.4))]);
    }

    #[test]
    fn an_audit_whose_plan_never_comes_is_reported_without_it() {
        let mut pairing = CyclePairing::default();
        assert!(pairing.audit(3, "a3", ()).is_empty());
        assert!(pairing.plan(4, 2.4).is_none());
        assert_eq!(
            peaks(&pairing.audit(4, "a4", ())),
            [("a3", None), ("a4", Some(2.4))]
        );
        assert!(pairing.audit(5, "a5", ()).is_empty());
        assert_eq!(pairing.finish().map(|c| c.audit), Some("a5"));
    }
}
