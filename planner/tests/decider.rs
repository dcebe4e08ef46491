//! The decision layer with the real SQP (IPOPT behind it) and verifier:
//! brake, steer into the lower peak, keep a change under way, and the
//! flagged fallback when no candidate is feasible.

use cis_core::road::{generate, LaneChangeSide, RoadSpec};
use cis_core::wire::{
    CandidateSide, CandidateTube, CommandKind, DecisionKind, Header, ObstacleTrack, TubeMsg,
};
use cis_core::VehicleParams;
use cis_planner::closed_loop::ControllerConfig;
use cis_planner::decider::{BrakingSettings, Decider};
use cis_planner::RobustOptions;

fn decider() -> Decider {
    // The seed problem's exact optimum (as `cis plan --robust off`).
    let config = ControllerConfig {
        robust: RobustOptions::OFF,
        ..ControllerConfig::default()
    };
    Decider::new(|| config.build(), BrakingSettings::default()).unwrap()
}

fn message(obstacle_m: f64, sides: &[LaneChangeSide]) -> (TubeMsg, cis_core::StateVector) {
    message_on(&RoadSpec::default(), obstacle_m, sides)
}

/// Perception's message on `road` with the obstacle `obstacle_m` ahead.
fn message_on(
    road: &RoadSpec,
    obstacle_m: f64,
    sides: &[LaneChangeSide],
) -> (TubeMsg, cis_core::StateVector) {
    let params = VehicleParams::default();
    let tube = |side| {
        let spec = RoadSpec {
            side,
            obstacle_m,
            ..road.clone()
        };
        generate(&spec, &params).unwrap()
    };
    let candidates: Vec<CandidateTube> = sides
        .iter()
        .map(|&side| CandidateTube {
            side: match side {
                LaneChangeSide::Outside => CandidateSide::Outside,
                LaneChangeSide::Inside => CandidateSide::Inside,
            },
            tube: tube(side).tube,
        })
        .collect();
    let first = tube(sides[0]);
    let message = TubeMsg {
        header: Header {
            version: cis_core::wire::WIRE_VERSION,
            sequence: 0,
            publisher_id: 1,
            stamp_ns: 0,
        },
        tube: first.tube,
        obstacle_present: true,
        cycle: 0,
        candidates,
        obstacle: Some(ObstacleTrack::on_host_lane(
            &first.spec,
            obstacle_m,
            0.0,
            0.0,
        )),
    };
    (message, first.initial_state)
}

#[test]
fn a_far_obstacle_is_braked_for_without_a_lane_change() {
    let mut decider = decider();
    let (message, state) = message(100.0, &[LaneChangeSide::Outside, LaneChangeSide::Inside]);
    let decided = decider.cycle(0, &state, &message);
    assert_eq!(decided.record.decision, DecisionKind::Brake);
    assert_eq!(decided.command.kind, CommandKind::Brake);
    assert!(decided.command.brake_request);
    assert_eq!(decided.command.rates, [0.0, 0.0]);
    // 100 - 2.46 m to the bumper; at 35 m/s, mu 0.8, 0.2 s on the r = 500 m
    // curve, 7 m + 250 asin(35^2 / (500 * 7.848)) m = 86.38 m needed
    // (85.05 m on a straight road).
    let margin = decided.record.braking_margin_m.unwrap();
    let needed_m = 7.0 + 250.0 * (1225.0f64 / (500.0 * 0.8 * 9.81)).asin();
    assert!(
        (margin - (100.0 - 2.46 - needed_m)).abs() < 0.01,
        "{margin}"
    );
    assert!(decided.record.candidates.is_empty(), "nothing solved");
}

/// Brakes that do nothing, on the 250 m curve behind an obstacle that
/// drives on at 20 m/s: the measured deceleration (none) must end the
/// braking. Inverting the friction circle instead read the lane's lateral
/// force as grip the brakes would get as the car slowed, and kept braking.
#[test]
fn dead_brakes_on_a_curve_behind_a_moving_obstacle_end_the_braking() {
    let road = RoadSpec {
        radius_m: Some(250.0),
        ..RoadSpec::default()
    };
    let sides = [LaneChangeSide::Outside, LaneChangeSide::Inside];
    let (mut message, state) = message_on(&road, 70.0, &sides);
    let (speed_m_s, obstacle_speed_m_s) = (state[cis_core::state::U], 20.0);
    let mut decider = decider();
    let mut decisions = Vec::new();
    for cycle in 0..8u64 {
        // The car keeps its speed; the gap closes at 15 m/s.
        let t_s = cycle as f64 * 0.1;
        message.cycle = cycle;
        message.obstacle = Some(ObstacleTrack::on_host_lane(
            &road,
            70.0 + obstacle_speed_m_s * t_s,
            speed_m_s * t_s,
            obstacle_speed_m_s,
        ));
        decisions.push(decider.cycle(cycle, &state, &message).record.decision);
    }
    // Braking avoids it when decided (15 m/s to shed from a 67.5 m gap).
    assert_eq!(decisions[0], DecisionKind::Brake, "{decisions:?}");
    let escalated = decisions.iter().position(|&d| d != DecisionKind::Brake);
    assert!(
        escalated.is_some_and(|cycle| cycle <= 5),
        "still braking with dead brakes: {decisions:?}"
    );
}

#[test]
fn the_lower_peak_wins_and_the_change_is_kept() {
    let mut decider = decider();
    let (message, state) = message(55.0, &[LaneChangeSide::Inside, LaneChangeSide::Outside]);
    let decided = decider.cycle(0, &state, &message);
    assert_eq!(decided.record.decision, DecisionKind::Steer);
    assert_eq!(decided.record.side, Some(CandidateSide::Outside));
    assert_eq!(decided.command.kind, CommandKind::Plan);
    assert!(!decided.command.brake_request);
    let peaks: Vec<(CandidateSide, Option<f64>, bool)> = decided
        .record
        .candidates
        .iter()
        .map(|c| (c.side, c.peak_slip_deg, c.verified))
        .collect();
    println!("candidates: {peaks:?}");
    let peak = |side| peaks.iter().find(|p| p.0 == side).unwrap().1.unwrap();
    // The README's results: outside 2.534 deg, inside 3.621 deg.
    assert!((peak(CandidateSide::Outside) - 2.534).abs() < 0.01);
    assert!((peak(CandidateSide::Inside) - 3.621).abs() < 0.01);
    let plan = decided.command.plan.as_ref().unwrap();
    assert!(plan.verdict.feasible);
    // Under way outside, it stays outside next cycle.
    let next = decider.predict_next_interval(0, &state, &decided.command.rates);
    let again = decider.cycle(
        1,
        &next,
        &TubeMsg {
            cycle: 1,
            ..message
        },
    );
    assert_eq!(again.record.side, Some(CandidateSide::Outside));
    assert_eq!(decider.under_way(), Some(CandidateSide::Outside));
}

#[test]
fn only_the_inside_lane_is_offered() {
    let mut decider = decider();
    let (message, state) = message(55.0, &[LaneChangeSide::Inside]);
    let decided = decider.cycle(0, &state, &message);
    assert_eq!(decided.record.decision, DecisionKind::Steer);
    assert_eq!(decided.record.side, Some(CandidateSide::Inside));
}

#[test]
fn no_feasible_candidate_brakes_fully_and_is_flagged() {
    let mut decider = decider();
    let (message, state) = message(12.0, &[LaneChangeSide::Outside, LaneChangeSide::Inside]);
    let decided = decider.cycle(0, &state, &message);
    assert_eq!(decided.record.decision, DecisionKind::NoneFeasible);
    assert!(decided.command.brake_request);
    assert!(
        matches!(
            decided.command.kind,
            CommandKind::Recovery | CommandKind::Fallback
        ),
        "{:?}",
        decided.command.kind
    );
    assert!(decided.record.candidates.iter().all(|c| !c.verified));
    // No lane at all: the same flagged braking.
    let mut decider = self::decider();
    let empty = TubeMsg {
        candidates: Vec::new(),
        ..message
    };
    let decided = decider.cycle(0, &state, &empty);
    assert_eq!(decided.record.decision, DecisionKind::NoneFeasible);
    assert_eq!(decided.command.kind, CommandKind::Fallback);
    assert!(decided.command.brake_request);
}

#[test]
fn the_decision_cap_cuts_each_candidates_cold_solve_only_while_several_are_open() {
    use cis_planner::PlanStatus;
    let cap = Some(std::time::Duration::from_nanos(1));
    let both = [LaneChangeSide::Outside, LaneChangeSide::Inside];
    // Two candidates, no change under way: each stops at its first
    // iteration past the cap (the first), as at a time budget.
    let mut capped = decider();
    capped.set_decision_time_budget(cap);
    let (message_both, state) = message(55.0, &both);
    let decided = capped.cycle(0, &state, &message_both);
    assert_eq!(decided.record.candidates.len(), 2);
    for c in &decided.record.candidates {
        assert_eq!(c.status, PlanStatus::TimeBudgetSpent, "{c:?}");
        assert_eq!(c.iterations, 1, "{c:?}");
    }
    // Without the cap the same cycle converges on both sides.
    let mut uncapped = decider();
    let decided = uncapped.cycle(0, &state, &message_both);
    for c in &decided.record.candidates {
        assert_eq!(c.status, PlanStatus::Converged, "{c:?}");
        assert!(c.verified && c.iterations > 1, "{c:?}");
    }
    // One candidate: nothing to decide between, so no cap.
    let mut single = decider();
    single.set_decision_time_budget(cap);
    let (message_one, state) = message(55.0, &[LaneChangeSide::Outside]);
    let decided = single.cycle(0, &state, &message_one);
    assert_eq!(decided.record.decision, DecisionKind::Steer);
    let c = &decided.record.candidates[0];
    assert_eq!(c.status, PlanStatus::Converged, "{c:?}");
    assert!((c.peak_slip_deg.unwrap() - 2.534).abs() < 0.01, "{c:?}");
}

#[test]
fn the_decision_cap_bounds_a_candidates_recovery_too() {
    use cis_core::state::Y;
    let both = [LaneChangeSide::Outside, LaneChangeSide::Inside];
    let (message, mut state) = message(55.0, &both);
    // 4 m towards the outside: in the outside lane, so outside the inside
    // candidate's tube. Its full problem cannot start, and only a recovery
    // solve can give it a plan.
    state[Y] += 4.0;
    let inside = |decided: &cis_planner::decider::DecidedCycle| {
        decided
            .record
            .candidates
            .iter()
            .find(|c| c.side == CandidateSide::Inside)
            .copied()
            .unwrap()
    };
    // Uncapped, the recovery runs and its iterations count for the side.
    let mut uncapped = decider();
    let decided = uncapped.cycle(0, &state, &message);
    let c = inside(&decided);
    assert!(!c.verified && c.iterations > 0, "{c:?}");
    // Under a cap already spent when the full problem fails, no recovery
    // starts: the candidate's answer does not wait for it.
    let mut capped = decider();
    capped.set_decision_time_budget(Some(std::time::Duration::from_nanos(1)));
    let decided = capped.cycle(0, &state, &message);
    let c = inside(&decided);
    assert_eq!(c.iterations, 0, "{c:?}");
}

/// A 0.6 m obstacle at the host lane's right edge, 55 m ahead, leaves room
/// to pass it in the host lane: perception offers that pass beside the
/// lane change, and the pass keeps far more grip, so the car swerves in
/// its lane instead of changing lanes.
#[test]
fn an_obstacle_that_leaves_room_is_passed_in_the_host_lane() {
    use cis_core::traffic::{candidates, CarOnRoad, Traffic};
    let road = RoadSpec {
        obstacle_width_m: Some(0.6),
        obstacle_offset_m: -1.5,
        ..RoadSpec::default()
    };
    let traffic = Traffic::single(LaneChangeSide::Outside);
    let car = CarOnRoad {
        arc_m: 0.0,
        speed_m_s: 35.0,
    };
    let (offered, dropped) = candidates(&road, &traffic, 55.0, 0.0, &car);
    assert_eq!(dropped, 0);
    let sides: Vec<_> = offered.iter().map(|c| c.side).collect();
    assert_eq!(sides, [CandidateSide::Outside, CandidateSide::Host]);
    let (mut message, state) = message_on(&road, 55.0, &[LaneChangeSide::Outside]);
    message.candidates = offered;
    let mut decider = decider();
    let decided = decider.cycle(0, &state, &message);
    let report = |side| {
        *decided
            .record
            .candidates
            .iter()
            .find(|c| c.side == side)
            .unwrap()
    };
    let (host, outside) = (report(CandidateSide::Host), report(CandidateSide::Outside));
    println!("host {host:?}\noutside {outside:?}");
    assert!(host.verified && outside.verified);
    assert!(host.peak_slip_deg.unwrap() < outside.peak_slip_deg.unwrap());
    assert_eq!(decided.record.decision, DecisionKind::Steer);
    assert_eq!(decided.record.side, Some(CandidateSide::Host));
    assert_eq!(decided.command.kind, CommandKind::Plan);
    assert!(!decided.command.brake_request);
    // Verified against the pass's tube: beside the obstacle, in its corridor.
    let plan = decided.command.plan.as_ref().unwrap();
    assert!(plan.verdict.feasible);
}
