//! Real-time command scheduling: a command is for one 100 ms cycle. One
//! for the running cycle applies at once; one for a later cycle (the
//! planner compensates its own delay, and may bridge one cycle and plan the
//! next) waits until its cycle starts; one for a cycle that is over is late.

use std::collections::BTreeMap;

use cis_core::wire::CommandMsg;

/// The planner plans at most two cycles ahead; more is a wrong or hostile
/// command, not a plan.
pub const MAX_CYCLES_AHEAD: u64 = 5;

/// What happened to an arriving command.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Arrival {
    /// For the running cycle: apply it now.
    ApplyNow,
    /// Held until its cycle starts.
    Pending,
    /// Its cycle is over: applying it would steer the wrong interval.
    Late,
    /// More than [`MAX_CYCLES_AHEAD`] cycles ahead.
    TooFarAhead,
}

/// Commands waiting for their cycle.
#[derive(Debug, Default)]
pub struct CommandSchedule {
    pending: BTreeMap<u64, CommandMsg>,
}

impl CommandSchedule {
    /// Files `command`, which arrived during `running_cycle`.
    pub fn arrive(&mut self, command: CommandMsg, running_cycle: u64) -> Arrival {
        if command.cycle < running_cycle {
            Arrival::Late
        } else if command.cycle == running_cycle {
            Arrival::ApplyNow
        } else if command.cycle - running_cycle > MAX_CYCLES_AHEAD {
            Arrival::TooFarAhead
        } else {
            // A newer command for the same cycle replaces the older one.
            self.pending.insert(command.cycle, command);
            Arrival::Pending
        }
    }

    /// The command for `cycle`, which is starting; anything older was
    /// superseded before its cycle came and is dropped.
    pub fn start_cycle(&mut self, cycle: u64) -> Option<CommandMsg> {
        self.pending.retain(|&c, _| c >= cycle);
        self.pending.remove(&cycle)
    }

    pub fn len(&self) -> usize {
        self.pending.len()
    }

    pub fn is_empty(&self) -> bool {
        self.pending.is_empty()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use cis_core::wire::{CommandKind, Header};

    fn command(cycle: u64, rate: f64) -> CommandMsg {
        CommandMsg {
            header: Header {
                version: cis_core::wire::WIRE_VERSION,
                sequence: 0,
                publisher_id: 1,
                stamp_ns: 0,
            },
            source_state_sequence: 0,
            source_state_stamp_ns: 0,
            cycle,
            kind: CommandKind::Plan,
            steering_rates_rad_s: [rate, 0.0],
            brake_request: false,
        }
    }

    #[test]
    fn a_bridge_and_the_plan_after_it_both_wait_for_their_cycles() {
        // At cycle 23 the planner bridges 24 and, a solve later, plans 25.
        let mut schedule = CommandSchedule::default();
        assert_eq!(schedule.arrive(command(24, 0.1), 23), Arrival::Pending);
        assert_eq!(schedule.arrive(command(25, 0.2), 23), Arrival::Pending);
        assert_eq!(
            schedule.start_cycle(24).map(|c| c.steering_rates_rad_s[0]),
            Some(0.1)
        );
        assert_eq!(
            schedule.start_cycle(25).map(|c| c.steering_rates_rad_s[0]),
            Some(0.2)
        );
        assert!(schedule.is_empty());
    }

    #[test]
    fn now_late_too_far_and_replaced() {
        let mut schedule = CommandSchedule::default();
        assert_eq!(schedule.arrive(command(7, 0.0), 7), Arrival::ApplyNow);
        assert_eq!(schedule.arrive(command(6, 0.0), 7), Arrival::Late);
        assert_eq!(
            schedule.arrive(command(7 + MAX_CYCLES_AHEAD + 1, 0.0), 7),
            Arrival::TooFarAhead
        );
        assert_eq!(schedule.arrive(command(8, 0.1), 7), Arrival::Pending);
        assert_eq!(schedule.arrive(command(8, 0.3), 7), Arrival::Pending);
        assert_eq!(schedule.len(), 1);
        assert_eq!(
            schedule.start_cycle(8).map(|c| c.steering_rates_rad_s[0]),
            Some(0.3)
        );
    }

    #[test]
    fn a_cycle_with_no_command_drops_the_superseded_ones() {
        let mut schedule = CommandSchedule::default();
        schedule.arrive(command(9, 0.1), 8);
        schedule.arrive(command(11, 0.2), 8);
        assert!(schedule.start_cycle(10).is_none(), "nothing for 10");
        assert_eq!(schedule.len(), 1, "9 is gone, 11 waits");
        assert!(schedule.start_cycle(11).is_some());
    }
}
