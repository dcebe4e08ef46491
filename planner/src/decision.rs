//! The CIS decision from the braking check and the candidate plans: brake
//! when braking alone avoids the obstacle (the seed's premise: steer only
//! when it does not), else steer into the verified candidate with the most
//! grip in reserve (the lowest peak slip), else brake fully and flag it.
//! Pure: the caller solves the candidates and carries out the decision.

use cis_core::braking::BrakingVerdict;
use cis_core::road::LaneChangeSide;

use crate::{Plan, PlanError};

/// One candidate manoeuvre as the decision sees it; `S` names its lane
/// (a neighbouring lane, or the wire's candidate side with the host lane).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Candidate<S = LaneChangeSide> {
    pub side: S,
    /// Whether the verifier accepted the plan.
    pub verified: bool,
    pub peak_slip_deg: f64,
    /// The largest violation relative to its tolerance (unit-free, so the
    /// families compare); 0 for a verified plan, infinite without a plan.
    pub violation: f64,
}

impl<S: Copy> Candidate<S> {
    /// The candidate a solve gave: a plan (verified), a rejected plan (its
    /// worst violation), or no plan at all.
    pub fn from_result(side: S, result: &Result<Plan, PlanError>) -> Self {
        let of_plan = |plan: &Plan| Self {
            side,
            verified: plan.verdict.feasible,
            peak_slip_deg: plan.peak_slip_deg,
            violation: match plan.verdict.largest_violation() {
                None => 0.0,
                Some(v) if v.excess.is_nan() => f64::INFINITY,
                Some(v) => v.excess / v.tolerance,
            },
        };
        match result {
            Ok(plan) => of_plan(plan),
            Err(PlanError::Infeasible { rejected, .. }) => Self {
                verified: false,
                ..of_plan(rejected)
            },
            Err(_) => Self {
                side,
                verified: false,
                peak_slip_deg: f64::NAN,
                violation: f64::INFINITY,
            },
        }
    }

    /// A verified plan with a number for its peak (NaN never wins).
    fn usable(&self) -> bool {
        self.verified && self.peak_slip_deg.is_finite()
    }
}

/// What to command.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Decision<S = LaneChangeSide> {
    /// Braking alone avoids the obstacle: no lane change.
    Brake,
    /// Change into `side`, whose verified plan peaks at `peak_slip_deg`.
    Steer { side: S, peak_slip_deg: f64 },
    /// Neither braking nor any verified plan avoids it: brake fully; the
    /// least-violating plan's side (never verified) is offered, flagged.
    NoneFeasible { least_violation: Option<S> },
}

/// Decides from the braking verdict and the candidates. `under_way` is the
/// side of a lane change already begun: it is kept while its plan stays
/// verified (no chattering between sides, and no abandoning a change
/// halfway for braking, which was judged along the host lane). Ties go
/// to the earlier candidate.
pub fn decide<S: Copy + PartialEq>(
    braking: &BrakingVerdict,
    candidates: &[Candidate<S>],
    under_way: Option<S>,
) -> Decision<S> {
    let steer = |c: &Candidate<S>| Decision::Steer {
        side: c.side,
        peak_slip_deg: c.peak_slip_deg,
    };
    if let Some(side) = under_way {
        if let Some(current) = candidates.iter().find(|c| c.side == side && c.usable()) {
            return steer(current);
        }
    } else if braking.avoids {
        return Decision::Brake;
    }
    let best = candidates.iter().filter(|c| c.usable()).reduce(|best, c| {
        if c.peak_slip_deg < best.peak_slip_deg {
            c
        } else {
            best
        }
    });
    match best {
        Some(best) => steer(best),
        None => Decision::NoneFeasible {
            least_violation: candidates
                .iter()
                .filter(|c| !c.violation.is_nan())
                .reduce(|best, c| {
                    if c.violation < best.violation {
                        c
                    } else {
                        best
                    }
                })
                .filter(|c| c.violation.is_finite())
                .map(|c| c.side),
        },
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use LaneChangeSide::{Inside, Outside};

    fn braking(avoids: bool) -> BrakingVerdict {
        BrakingVerdict {
            avoids,
            margin_m: if avoids { 10.0 } else { -10.0 },
            closing_distance_m: 85.0,
            stopping_distance_m: 85.0,
            deceleration_m_s2: 7.848,
        }
    }

    fn verified(side: LaneChangeSide, peak_slip_deg: f64) -> Candidate {
        Candidate {
            side,
            verified: true,
            peak_slip_deg,
            violation: 0.0,
        }
    }

    fn rejected(side: LaneChangeSide, violation: f64) -> Candidate {
        Candidate {
            side,
            verified: false,
            peak_slip_deg: 8.0,
            violation,
        }
    }

    #[test]
    fn braking_first_when_it_avoids_the_obstacle() {
        let both = [verified(Outside, 2.5), verified(Inside, 3.6)];
        assert_eq!(decide(&braking(true), &both, None), Decision::Brake);
        let none: [Candidate; 0] = [];
        assert_eq!(decide(&braking(true), &none, None), Decision::Brake);
    }

    #[test]
    fn the_lowest_verified_peak_wins() {
        let both = [verified(Inside, 3.6), verified(Outside, 2.5)];
        assert_eq!(
            decide(&braking(false), &both, None),
            Decision::Steer {
                side: Outside,
                peak_slip_deg: 2.5
            }
        );
        // A rejected plan with a lower peak does not count.
        let one = [rejected(Outside, 3.0), verified(Inside, 3.6)];
        assert_eq!(
            decide(&braking(false), &one, None),
            Decision::Steer {
                side: Inside,
                peak_slip_deg: 3.6
            }
        );
        // Equal peaks: the earlier candidate.
        let tie = [verified(Inside, 3.0), verified(Outside, 3.0)];
        assert!(matches!(
            decide(&braking(false), &tie, None),
            Decision::Steer { side: Inside, .. }
        ));
    }

    #[test]
    fn a_change_under_way_is_kept_until_its_lane_fails() {
        let both = [verified(Outside, 4.0), verified(Inside, 3.0)];
        assert_eq!(
            decide(&braking(false), &both, Some(Outside)),
            Decision::Steer {
                side: Outside,
                peak_slip_deg: 4.0
            }
        );
        // Not abandoned halfway because braking would now do.
        assert!(matches!(
            decide(&braking(true), &both, Some(Outside)),
            Decision::Steer { side: Outside, .. }
        ));
        let outside_lost = [rejected(Outside, 2.0), verified(Inside, 3.0)];
        assert!(matches!(
            decide(&braking(false), &outside_lost, Some(Outside)),
            Decision::Steer { side: Inside, .. }
        ));
    }

    #[test]
    fn none_feasible_offers_the_least_violating_plan() {
        let both = [rejected(Outside, 40.0), rejected(Inside, 3.0)];
        assert_eq!(
            decide(&braking(false), &both, None),
            Decision::NoneFeasible {
                least_violation: Some(Inside)
            }
        );
        let no_plans = [rejected(Outside, f64::INFINITY), rejected(Inside, f64::NAN)];
        assert_eq!(
            decide(&braking(false), &no_plans, Some(Outside)),
            Decision::NoneFeasible {
                least_violation: None
            }
        );
        // A "verified" plan without a number for its peak is not usable.
        let nan = [verified(Outside, f64::NAN)];
        assert!(matches!(
            decide(&braking(false), &nan, None),
            Decision::NoneFeasible { .. }
        ));
    }
}
