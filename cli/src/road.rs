//! The road flags of every binary that builds the seed road or its variant
//! (`cis plan`, `perception-stub`, `vehicle-sim`): one definition, so their
//! `--help`, defaults and parsing agree.

use cis_core::road::{LaneChangeSide, Turn, RADIUS_RANGE_M};

/// Direction of the curve (`--turn`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum CurveTurn {
    /// Clockwise, as in the seed.
    Right,
    Left,
}

impl From<CurveTurn> for Turn {
    fn from(turn: CurveTurn) -> Self {
        match turn {
            CurveTurn::Right => Turn::Right,
            CurveTurn::Left => Turn::Left,
        }
    }
}

/// A neighbouring lane (`--side`, and the lanes of `perception-stub`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum Side {
    /// The lane away from the curve's centre (left on the seed's right-hand curve).
    Outside,
    /// The lane towards the curve's centre.
    Inside,
}

impl From<Side> for LaneChangeSide {
    fn from(side: Side) -> Self {
        match side {
            Side::Outside => LaneChangeSide::Outside,
            Side::Inside => LaneChangeSide::Inside,
        }
    }
}

impl Side {
    /// The value as typed on the command line.
    pub fn name(self) -> &'static str {
        match self {
            Side::Outside => "outside",
            Side::Inside => "inside",
        }
    }
}

/// The road: a curve of a radius and direction, or a straight road.
#[derive(Debug, Clone, PartialEq, clap::Args)]
pub struct RoadArgs {
    /// Radius of the host lane's centre, m, in [20, 100000].
    // Negative numbers are values, rejected by value with the option named.
    #[arg(
        long,
        value_name = "M",
        default_value_t = 500.0,
        conflicts_with = "straight",
        allow_negative_numbers = true
    )]
    pub radius: f64,
    /// A straight road instead of the curve.
    #[arg(long)]
    pub straight: bool,
    /// Direction of the curve.
    #[arg(long, value_enum, default_value = "right")]
    pub turn: CurveTurn,
}

/// The lane change's side.
#[derive(Debug, Clone, PartialEq, Eq, clap::Args)]
pub struct SideArgs {
    /// Which neighbouring lane the car changes into.
    #[arg(long, value_enum, default_value = "outside")]
    pub side: Side,
}

/// A road flag outside its range, named as the user typed it.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("--radius {}: must be in [{}, {}] m", compact(*radius_m), RADIUS_RANGE_M.0, RADIUS_RANGE_M.1)]
pub struct RadiusOutOfRange {
    pub radius_m: f64,
}

impl RoadArgs {
    /// The radius, m; `None` for a straight road.
    pub fn radius_m(&self) -> Option<f64> {
        (!self.straight).then_some(self.radius)
    }

    /// The radius checked against [`RADIUS_RANGE_M`] (a straight road has none).
    pub fn check(&self) -> Result<(), RadiusOutOfRange> {
        let (min, max) = RADIUS_RANGE_M;
        match self.radius_m() {
            // Written so that NaN fails too.
            Some(r) if !(r >= min && r <= max) => Err(RadiusOutOfRange { radius_m: r }),
            _ => Ok(()),
        }
    }

    /// "r = 500 m" or "straight road", for titles and summaries.
    pub fn label(&self) -> String {
        match self.radius_m() {
            Some(r) => format!("r = {r} m"),
            None => "straight road".to_owned(),
        }
    }
}

/// A number as typed, or in exponent form when it would be long.
pub fn compact(value: f64) -> String {
    if value != 0.0 && value.is_finite() && !(1e-3..1e6).contains(&value.abs()) {
        format!("{value:e}")
    } else {
        format!("{value}")
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use clap::Parser;

    #[derive(Parser)]
    struct Cli {
        #[command(flatten)]
        road: RoadArgs,
        #[command(flatten)]
        side: SideArgs,
    }

    fn parse(args: &[&str]) -> Result<Cli, clap::Error> {
        Cli::try_parse_from(std::iter::once("test").chain(args.iter().copied()))
    }

    #[test]
    fn defaults_are_the_seed_road() {
        let cli = parse(&[]).unwrap();
        assert_eq!(cli.road.radius_m(), Some(500.0));
        assert_eq!(Turn::from(cli.road.turn), Turn::Right);
        assert_eq!(LaneChangeSide::from(cli.side.side), LaneChangeSide::Outside);
        assert_eq!(cli.road.check(), Ok(()));
        assert_eq!(cli.road.label(), "r = 500 m");
    }

    #[test]
    fn negative_radii_parse_and_are_rejected_by_value() {
        let cli = parse(&["--radius", "-100"]).unwrap();
        let error = cli.road.check().unwrap_err().to_string();
        assert_eq!(error, "--radius -100: must be in [20, 100000] m");
        let error = parse(&["--radius", "1e308"])
            .unwrap()
            .road
            .check()
            .unwrap_err();
        assert_eq!(
            error.to_string(),
            "--radius 1e308: must be in [20, 100000] m"
        );
        assert!(parse(&["--radius", "NaN"]).unwrap().road.check().is_err());
    }

    #[test]
    fn straight_has_no_radius_and_conflicts_with_one() {
        let cli = parse(&["--straight", "--turn", "left", "--side", "inside"]).unwrap();
        assert_eq!(cli.road.radius_m(), None);
        assert_eq!(cli.road.check(), Ok(()));
        assert_eq!(cli.road.label(), "straight road");
        assert_eq!(cli.side.side.name(), "inside");
        let error = parse(&["--straight", "--radius", "300"]).err().unwrap();
        assert_eq!(error.kind(), clap::error::ErrorKind::ArgumentConflict);
    }
}
