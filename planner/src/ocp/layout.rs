//! Indexing of the NLP: variables, constraint rows and the Jacobian's
//! sparsity. Fixed for a given horizon and formulation, so it is built once
//! and the solve loop only fills values.
//!
//! Variables: front steering rates (one per interval), then rear rates
//! (four-wheel steering only), then the epigraph variable `s` (degrees).
//! A state at integration point `p` depends only on the controls of the
//! intervals up to `(p - 1) / steps_per_interval`, so each point row is a
//! dense prefix per axis.

use crate::options::{ConstraintForm, ObjectiveForm, PlannerOptions};

/// The columns a constraint row touches.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum RowPattern {
    /// The controls of intervals `0..=last_interval` on every axis, then `s` if `with_s`.
    Prefix { last_interval: usize, with_s: bool },
    /// Every control.
    Dense,
    /// The controls of one axis before knot `knot` (the steering angle there).
    Knot { axis: usize, knot: usize },
}

/// How the slip enters the rows.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SlipRows {
    /// `alpha_f / s, alpha_r / s` in `[-1, 1]` at every point: `|alpha| <= s`
    /// as one two-sided row per slip (s > 0 is a bound). Half the rows of the
    /// split form `alpha - s <= 0 <= alpha + s`, which matters: IPOPT's time
    /// goes into factorising these rows.
    Epigraph,
    /// `alpha_f, alpha_r` in `[-limit, limit]` at every point.
    PerPoint,
    /// `KS(+-alpha_f), KS(+-alpha_r) <= limit`.
    Ks,
    /// One row per interval: `KS(+-alpha_f, +-alpha_r) - s <= 0` with the
    /// epigraph, `<= limit` without.
    IntervalKs,
}

/// How the tube edges enter the rows.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum EdgeRows {
    /// `d_right, d_left <= 0` at every point.
    PerPoint,
    /// `KS(d_right), KS(d_left) <= 0` over the horizon.
    Ks,
    /// One row per interval: `KS(d_right, d_left) <= 0`.
    IntervalKs,
}

#[derive(Debug, Clone)]
pub struct Layout {
    pub intervals: usize,
    pub steps_per_interval: usize,
    /// Integration points after the initial one (300).
    pub points: usize,
    /// 1 (front only) or 2 (four-wheel steering).
    pub axes: usize,
    pub controls: usize,
    pub epigraph: bool,
    /// The KS objective is evaluated (false: the solver keeps its own peak
    /// variable outside the layout, as the SQP does).
    pub ks_objective: bool,
    pub variables: usize,
    pub slip_rows: SlipRows,
    pub edge_rows: EdgeRows,
    pub slip_start: usize,
    pub edge_start: usize,
    pub angle_start: usize,
    pub terminal_start: usize,
    pub terminal_rows: usize,
    pub constraints: usize,
    patterns: Vec<RowPattern>,
    row_offsets: Vec<usize>,
    /// Slot of integration point `p` among the points that have per-point
    /// rows (`None`: the point is left out of the working set).
    point_slots: Vec<Option<usize>>,
}

impl Layout {
    pub fn new(options: &PlannerOptions) -> Self {
        let all = vec![true; options.horizon.steps() + 1];
        Self::with_points(options, &all)
    }

    /// A layout whose per-point rows exist only at the points where
    /// `selected[p]` is true (index 0, the fixed initial state, is ignored).
    pub fn with_points(options: &PlannerOptions, selected: &[bool]) -> Self {
        let horizon = options.horizon;
        let intervals = horizon.intervals;
        let steps_per_interval = horizon.steps_per_interval;
        let points = horizon.steps();
        let axes = if options.four_wheel { 2 } else { 1 };
        let controls = intervals * axes;
        let epigraph = matches!(options.objective, ObjectiveForm::Epigraph);
        let slip_rows = match (options.objective, options.slip_constraints) {
            (_, ConstraintForm::KsPerInterval { .. }) => SlipRows::IntervalKs,
            (ObjectiveForm::Epigraph, _) => SlipRows::Epigraph,
            (_, ConstraintForm::PerPoint) => SlipRows::PerPoint,
            (_, ConstraintForm::Ks { .. }) => SlipRows::Ks,
        };
        let edge_rows = match options.edge_constraints {
            ConstraintForm::PerPoint => EdgeRows::PerPoint,
            ConstraintForm::Ks { .. } => EdgeRows::Ks,
            ConstraintForm::KsPerInterval { .. } => EdgeRows::IntervalKs,
        };
        let last_interval = |point: usize| (point - 1) / steps_per_interval;
        let mut point_slots = vec![None; points + 1];
        let mut slot = 0;
        for p in 1..=points {
            if selected.get(p).copied().unwrap_or(true) {
                point_slots[p] = Some(slot);
                slot += 1;
            }
        }
        let chosen: Vec<usize> = (1..=points).filter(|&p| point_slots[p].is_some()).collect();

        let mut patterns = Vec::new();
        let slip_start = 0;
        match slip_rows {
            SlipRows::Epigraph => {
                for &p in &chosen {
                    let row = RowPattern::Prefix {
                        last_interval: last_interval(p),
                        with_s: true,
                    };
                    patterns.extend([row; 2]);
                }
            }
            SlipRows::PerPoint => {
                for &p in &chosen {
                    let row = RowPattern::Prefix {
                        last_interval: last_interval(p),
                        with_s: false,
                    };
                    patterns.extend([row; 2]);
                }
            }
            SlipRows::Ks => patterns.extend([RowPattern::Dense; 2]),
            SlipRows::IntervalKs => patterns.extend((0..intervals).map(|j| RowPattern::Prefix {
                last_interval: j,
                with_s: epigraph,
            })),
        }
        let edge_start = patterns.len();
        match edge_rows {
            EdgeRows::PerPoint => {
                for &p in &chosen {
                    let row = RowPattern::Prefix {
                        last_interval: last_interval(p),
                        with_s: false,
                    };
                    patterns.extend([row; 2]);
                }
            }
            EdgeRows::Ks => patterns.extend([RowPattern::Dense; 2]),
            EdgeRows::IntervalKs => patterns.extend((0..intervals).map(|j| RowPattern::Prefix {
                last_interval: j,
                with_s: false,
            })),
        }
        let angle_start = patterns.len();
        for axis in 0..axes {
            for knot in 1..=intervals {
                patterns.push(RowPattern::Knot { axis, knot });
            }
        }
        let terminal_start = patterns.len();
        // v, omega, delta_f, [delta_r], lane offset, course angle.
        let terminal_rows = 5 + (axes - 1);
        patterns.extend(std::iter::repeat_n(RowPattern::Dense, terminal_rows));

        let mut layout = Self {
            intervals,
            steps_per_interval,
            points,
            axes,
            controls,
            epigraph,
            ks_objective: !epigraph,
            variables: controls + usize::from(epigraph),
            slip_rows,
            edge_rows,
            slip_start,
            edge_start,
            angle_start,
            terminal_start,
            terminal_rows,
            constraints: patterns.len(),
            patterns,
            row_offsets: Vec::new(),
            point_slots,
        };
        let mut offset = 0;
        layout.row_offsets = layout
            .patterns
            .iter()
            .map(|pattern| {
                let start = offset;
                offset += layout.pattern_len(pattern);
                start
            })
            .chain(std::iter::once(0))
            .collect();
        *layout.row_offsets.last_mut().expect("one sentinel") = offset;
        layout
    }

    /// Slot of point `p` in the per-point blocks, if it has rows.
    pub fn point_slot(&self, p: usize) -> Option<usize> {
        self.point_slots[p]
    }

    /// Whether every point has its per-point rows.
    pub fn has_all_points(&self) -> bool {
        self.point_slots[1..].iter().all(Option::is_some)
    }

    pub fn jacobian_nonzeros(&self) -> usize {
        self.row_offsets[self.constraints]
    }

    /// The same layout without the KS objective, for a solver that keeps
    /// its own peak variable (its exponentials are a tenth of an evaluation).
    pub fn without_objective(mut self) -> Self {
        self.ks_objective = false;
        self
    }

    pub fn epigraph_column(&self) -> usize {
        self.controls
    }

    /// Column of interval `interval`'s rate on `axis` (0 front, 1 rear).
    pub fn control_column(&self, axis: usize, interval: usize) -> usize {
        axis * self.intervals + interval
    }

    pub fn pattern(&self, row: usize) -> RowPattern {
        self.patterns[row]
    }

    pub fn row_offset(&self, row: usize) -> usize {
        self.row_offsets[row]
    }

    fn pattern_len(&self, pattern: &RowPattern) -> usize {
        match *pattern {
            RowPattern::Prefix {
                last_interval,
                with_s,
            } => (last_interval + 1) * self.axes + usize::from(with_s),
            RowPattern::Dense => self.controls,
            RowPattern::Knot { knot, .. } => knot,
        }
    }

    /// Writes the (row, column) pairs of every nonzero.
    pub fn structure(&self, rows: &mut [i32], cols: &mut [i32]) {
        let mut k = 0;
        for (row, pattern) in self.patterns.iter().enumerate() {
            let mut push = |col: usize| {
                rows[k] = row as i32;
                cols[k] = col as i32;
                k += 1;
            };
            match *pattern {
                RowPattern::Prefix {
                    last_interval,
                    with_s,
                } => {
                    for axis in 0..self.axes {
                        (0..=last_interval).for_each(|j| push(self.control_column(axis, j)));
                    }
                    if with_s {
                        push(self.epigraph_column());
                    }
                }
                RowPattern::Dense => (0..self.controls).for_each(&mut push),
                RowPattern::Knot { axis, knot } => {
                    (0..knot).for_each(|j| push(self.control_column(axis, j)))
                }
            }
        }
        debug_assert_eq!(k, self.jacobian_nonzeros());
    }

    /// Writes a row's values from a dense gradient over the controls (and the
    /// coefficient of `s`), in the order of [`Layout::structure`].
    pub fn write_row(
        &self,
        values: &mut [f64],
        row: usize,
        control_gradient: &[f64],
        s_coefficient: f64,
    ) {
        let mut k = self.row_offsets[row];
        match self.patterns[row] {
            RowPattern::Prefix {
                last_interval,
                with_s,
            } => {
                for axis in 0..self.axes {
                    let start = self.control_column(axis, 0);
                    values[k..k + last_interval + 1]
                        .copy_from_slice(&control_gradient[start..start + last_interval + 1]);
                    k += last_interval + 1;
                }
                if with_s {
                    values[k] = s_coefficient;
                }
            }
            RowPattern::Dense => values[k..k + self.controls].copy_from_slice(control_gradient),
            RowPattern::Knot { axis, knot } => {
                let start = self.control_column(axis, 0);
                values[k..k + knot].copy_from_slice(&control_gradient[start..start + knot]);
            }
        }
    }

    /// Rows per integration point in the slip block (0 when aggregated).
    pub fn slip_rows_per_point(&self) -> usize {
        match self.slip_rows {
            SlipRows::Epigraph | SlipRows::PerPoint => 2,
            SlipRows::Ks | SlipRows::IntervalKs => 0,
        }
    }
}
