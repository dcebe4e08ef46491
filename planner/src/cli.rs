//! Command-line argument groups shared by the binaries that plan (`cis`
//! and the `planner` process), so each option is defined once.

use crate::closed_loop::DEFAULT_ITERATION_BUDGET;
use crate::estimate::EstimatorOptions;
use crate::options::{IterationBudget, RobustOptions};

/// On or off.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum Toggle {
    On,
    Off,
}

/// Robust planning: the back-off and the modelled actuator.
#[derive(Debug, Clone, clap::Args)]
pub struct RobustArgs {
    /// Robust planning for a plant that differs from the model: the plan
    /// keeps a back-off inside the tube that grows over the prediction.
    /// `off` plans the seed problem's exact optimum (zero margin).
    #[arg(long, value_enum, default_value = "on")]
    pub robust: Toggle,
    /// With --robust on: the back-off inside the tube once grown, m, in [0, 1].
    #[arg(long, value_name = "M", default_value_t = RobustOptions::CLOSED_LOOP.tube_margin_m)]
    pub tube_margin: f64,
    /// With --robust on: the time over which the back-off grows from 0, s, in [0, 3].
    #[arg(long, value_name = "S",
        value_parser = cis_core::duration::seconds, default_value_t = RobustOptions::CLOSED_LOOP.margin_growth_s)]
    pub margin_growth: f64,
    /// The steering actuator's lag (first-order time constant) that the
    /// prediction models, ms, in [0, 500]; 0 = the ideal actuator. Set it
    /// when the car's lag is known (with either --robust).
    #[arg(long, value_name = "MS",
        value_parser = cis_core::duration::millis, default_value_t = 0.0)]
    pub model_actuator_lag: f64,
    /// With --robust on: estimate each axle's grip and the actuator's lag
    /// online from the state stream, and plan with the estimates.
    #[arg(long, value_enum, default_value = "on")]
    pub estimate: Toggle,
    /// With --estimate on: plan with the estimated friction less this many
    /// standard deviations of its uncertainty, in [0, 3]: cautious while
    /// the estimate is young, the estimate itself once it has converged.
    #[arg(long, value_name = "SIGMAS", default_value_t = EstimatorOptions::ON.friction_confidence_sigmas)]
    pub grip_confidence: f64,
    /// With --estimate on: plan with a friction estimate that has fallen
    /// from the model's value this many times further below it, fading as
    /// the estimate converges, in [0, 3] (0 = the estimate itself).
    #[arg(long, value_name = "K", default_value_t = EstimatorOptions::ON.friction_lead)]
    pub grip_lead: f64,
    /// SQP iterations a warm-started cycle's solve may take, in [1, 500];
    /// 0 = no bound for either start (a solve that does not finish then
    /// gets IPOPT behind it). At the bound the iterate is verified: a plan
    /// if it holds every constraint, else the cycle's least violation (a
    /// recovery). A bound on effort, the same in lockstep and real time.
    #[arg(long, value_name = "N", default_value_t = DEFAULT_ITERATION_BUDGET.warm)]
    pub warm_iterations: usize,
    /// SQP iterations a cold-started cycle's solve may take (the
    /// manoeuvre's first, or after a recovery), in [1, 500].
    #[arg(long, value_name = "N", default_value_t = DEFAULT_ITERATION_BUDGET.cold)]
    pub cold_iterations: usize,
}

impl RobustArgs {
    /// The flags that reproduce these arguments where they differ from the
    /// defaults (for replay commands), each with a leading space.
    pub fn replay_flags(&self) -> String {
        let defaults = RobustOptions::CLOSED_LOOP;
        let mut flags = String::new();
        if self.robust == Toggle::Off {
            flags.push_str(" --robust off");
        }
        if self.tube_margin != defaults.tube_margin_m {
            flags.push_str(&format!(" --tube-margin {}", self.tube_margin));
        }
        if self.margin_growth != defaults.margin_growth_s {
            flags.push_str(&format!(" --margin-growth {}", self.margin_growth));
        }
        if self.model_actuator_lag != 0.0 {
            flags.push_str(&format!(
                " --model-actuator-lag {}",
                self.model_actuator_lag
            ));
        }
        if self.estimate == Toggle::Off {
            flags.push_str(" --estimate off");
        }
        if self.grip_confidence != EstimatorOptions::ON.friction_confidence_sigmas {
            flags.push_str(&format!(" --grip-confidence {}", self.grip_confidence));
        }
        if self.grip_lead != EstimatorOptions::ON.friction_lead {
            flags.push_str(&format!(" --grip-lead {}", self.grip_lead));
        }
        if self.warm_iterations != DEFAULT_ITERATION_BUDGET.warm {
            flags.push_str(&format!(" --warm-iterations {}", self.warm_iterations));
        }
        if self.cold_iterations != DEFAULT_ITERATION_BUDGET.cold {
            flags.push_str(&format!(" --cold-iterations {}", self.cold_iterations));
        }
        flags
    }

    /// The iteration budget these arguments give (`None`: unbounded), or an
    /// error naming the flag.
    pub fn iteration_budget(&self) -> Result<Option<IterationBudget>, FlagRangeError> {
        if self.warm_iterations == 0 {
            return Ok(None);
        }
        for (flag, n) in [
            ("--warm-iterations", self.warm_iterations),
            ("--cold-iterations", self.cold_iterations),
        ] {
            if !(1..=500).contains(&n) {
                return Err(FlagRangeError {
                    flag,
                    value: n.to_string(),
                    range: "[1, 500]".into(),
                });
            }
        }
        Ok(Some(IterationBudget {
            warm: self.warm_iterations,
            cold: self.cold_iterations,
        }))
    }

    /// The options these arguments give, or an error naming the flag.
    pub fn options(&self) -> Result<RobustOptions, FlagRangeError> {
        let checks = [
            ("--tube-margin", self.tube_margin, 1.0),
            ("--margin-growth", self.margin_growth, 3.0),
            ("--model-actuator-lag", self.model_actuator_lag, 500.0),
            ("--grip-confidence", self.grip_confidence, 3.0),
            ("--grip-lead", self.grip_lead, 3.0),
        ];
        for (flag, value, max) in checks {
            if !(value.is_finite() && (0.0..=max).contains(&value)) {
                return Err(FlagRangeError {
                    flag,
                    value: value.to_string(),
                    range: format!("[0, {max}]"),
                });
            }
        }
        let mut options = match self.robust {
            Toggle::On => RobustOptions {
                tube_margin_m: self.tube_margin,
                margin_growth_s: self.margin_growth,
                ..RobustOptions::CLOSED_LOOP
            },
            Toggle::Off => RobustOptions::OFF,
        };
        options.actuator_lag_s = self.model_actuator_lag * 1e-3;
        if self.estimate == Toggle::Off {
            options.estimation = EstimatorOptions::OFF;
        } else if self.robust == Toggle::On {
            options.estimation.friction_confidence_sigmas = self.grip_confidence;
            options.estimation.friction_lead = self.grip_lead;
        }
        Ok(options)
    }
}

/// A flag's value out of its range.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("{flag} must be in {range}, got {value}")]
pub struct FlagRangeError {
    pub flag: &'static str,
    /// The value as given (after unit conversion).
    pub value: String,
    /// The accepted range, e.g. `[1, 500]`.
    pub range: String,
}

#[cfg(test)]
mod tests {
    use super::*;
    use clap::Parser;

    #[derive(Parser)]
    struct Cli {
        #[command(flatten)]
        robust: RobustArgs,
    }

    fn parse(args: &[&str]) -> RobustArgs {
        Cli::try_parse_from(std::iter::once("test").chain(args.iter().copied()))
            .expect("parses")
            .robust
    }

    #[test]
    fn defaults_are_the_closed_loop_options() {
        assert_eq!(parse(&[]).options().unwrap(), RobustOptions::CLOSED_LOOP);
        assert_eq!(
            parse(&["--robust", "off"]).options().unwrap(),
            RobustOptions::OFF
        );
        let lagged = parse(&["--robust", "off", "--model-actuator-lag", "100"]);
        assert_eq!(lagged.options().unwrap().actuator_lag_s, 0.1);
    }

    #[test]
    fn out_of_range_values_name_the_flag() {
        let error = parse(&["--tube-margin=-0.1"]).options().unwrap_err();
        assert_eq!(
            (error.flag, error.value.as_str()),
            ("--tube-margin", "-0.1")
        );
        assert_eq!(
            error.to_string(),
            "--tube-margin must be in [0, 1], got -0.1"
        );
        let error = parse(&["--model-actuator-lag", "NaN"])
            .options()
            .unwrap_err();
        assert_eq!(error.flag, "--model-actuator-lag", "{error}");
    }

    #[test]
    fn the_iteration_budget_is_checked_and_zero_turns_it_off() {
        assert_eq!(
            parse(&[]).iteration_budget().unwrap(),
            Some(DEFAULT_ITERATION_BUDGET)
        );
        assert_eq!(
            parse(&["--warm-iterations", "0"])
                .iteration_budget()
                .unwrap(),
            None
        );
        let error = parse(&["--cold-iterations", "0"])
            .iteration_budget()
            .unwrap_err();
        assert_eq!(
            (error.flag, error.value.as_str()),
            ("--cold-iterations", "0")
        );
        let error = parse(&["--warm-iterations", "501"])
            .iteration_budget()
            .unwrap_err();
        assert_eq!(
            error.to_string(),
            "--warm-iterations must be in [1, 500], got 501"
        );
        let flags = parse(&["--warm-iterations", "9"]).replay_flags();
        assert_eq!(flags, " --warm-iterations 9");
    }

    #[test]
    fn replay_flags_reproduce_the_options() {
        let args = parse(&["--tube-margin", "0.12", "--estimate", "off"]);
        let flags = args.replay_flags();
        let words: Vec<&str> = flags.split_whitespace().collect();
        let again = parse(&words);
        assert_eq!(again.options().unwrap(), args.options().unwrap());
        assert!(parse(&[]).replay_flags().is_empty());
    }
}
