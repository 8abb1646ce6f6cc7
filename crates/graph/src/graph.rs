//! `FactorGraph`: a set of factors and the keys held fixed.

use std::collections::BTreeSet;

use rayon::prelude::*;

use crate::factor::{Factor, FactorVars};
use crate::{GraphError, Key, Values};

/// A nonlinear factor graph.
#[derive(Debug, Default)]
pub struct FactorGraph {
    factors: Vec<Box<dyn Factor>>,
    fixed: BTreeSet<Key>,
}

impl FactorGraph {
    /// An empty graph.
    pub fn new() -> Self {
        Self::default()
    }

    /// Adds a factor; returns its index.
    pub fn add(&mut self, factor: impl Factor + 'static) -> usize {
        self.add_boxed(Box::new(factor))
    }

    /// Adds a boxed factor; returns its index.
    pub fn add_boxed(&mut self, factor: Box<dyn Factor>) -> usize {
        self.factors.push(factor);
        self.factors.len() - 1
    }

    /// The factors, in insertion order.
    pub fn factors(&self) -> &[Box<dyn Factor>] {
        &self.factors
    }

    /// Number of factors.
    pub fn len(&self) -> usize {
        self.factors.len()
    }

    /// Whether the graph has no factors.
    pub fn is_empty(&self) -> bool {
        self.factors.is_empty()
    }

    /// Holds the variable `key` constant during optimisation (g2o's `FIX`).
    pub fn fix(&mut self, key: Key) {
        self.fixed.insert(key);
    }

    /// The fixed keys.
    pub fn fixed_keys(&self) -> &BTreeSet<Key> {
        &self.fixed
    }

    /// Positions in `values` of each factor's keys, with the checks that
    /// every key has a value and every residual matches its noise model.
    pub fn factor_positions(&self, values: &Values) -> Result<Vec<Vec<usize>>, GraphError> {
        for &k in &self.fixed {
            if !values.contains(k) {
                return Err(GraphError::MissingFixed(k));
            }
        }
        self.factors
            .iter()
            .enumerate()
            .map(|(i, f)| {
                if f.residual_dim() != f.noise().model.dim() {
                    return Err(GraphError::InvalidFactor {
                        factor: i,
                        message: format!(
                            "residual has dimension {} but the noise model {}",
                            f.residual_dim(),
                            f.noise().model.dim()
                        ),
                    });
                }
                f.keys()
                    .iter()
                    .map(|&key| {
                        values
                            .position(key)
                            .ok_or(GraphError::MissingVariable { factor: i, key })
                    })
                    .collect()
            })
            .collect()
    }

    /// Error of each factor: `rho(|R r|)` or `|R r|^2 / 2`.
    pub fn factor_errors(&self, values: &Values) -> Result<Vec<f64>, GraphError> {
        let positions = self.factor_positions(values)?;
        self.factor_errors_at(values, &positions)
    }

    /// [`factor_errors`](Self::factor_errors) with precomputed positions.
    pub(crate) fn factor_errors_at(
        &self,
        values: &Values,
        positions: &[Vec<usize>],
    ) -> Result<Vec<f64>, GraphError> {
        self.factors
            .par_iter()
            .zip(positions.par_iter())
            .enumerate()
            .map_init(Vec::new, |r, (i, (f, pos))| {
                r.resize(f.residual_dim(), 0.0);
                let vars = FactorVars::new(f.keys(), values.slots(), pos);
                f.evaluate(&vars, r, None).map_err(|e| with_factor(e, i))?;
                let e = f.noise().error_in_place(r);
                if e.is_finite() {
                    Ok(e)
                } else {
                    Err(GraphError::NonFinite { factor: i })
                }
            })
            .collect()
    }

    /// Total error `sum_f error_f`, GTSAM's `graph.error(values)`.
    /// Summed in factor order, so it does not depend on the thread count.
    pub fn error(&self, values: &Values) -> Result<f64, GraphError> {
        Ok(self.factor_errors(values)?.iter().sum())
    }
}

/// Attaches the factor index to errors raised inside a factor.
pub(crate) fn with_factor(e: GraphError, factor: usize) -> GraphError {
    match e {
        GraphError::MissingVariable { key, .. } => GraphError::MissingVariable { factor, key },
        GraphError::WrongType {
            key,
            expected,
            found,
        } => GraphError::InvalidFactor {
            factor,
            message: format!("variable {key} is a {found}, expected a {expected}"),
        },
        other => other,
    }
}
