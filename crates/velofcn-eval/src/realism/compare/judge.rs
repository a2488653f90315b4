//! The verdict of one statistic, and the comparison row it goes in.

use super::Comparison;

/// How a verdict reads one statistic's headline number.
pub(super) struct Judge {
    /// The phrase after "sim" ("rows fill").
    what: &'static str,
    /// Decimals printed.
    decimals: usize,
    /// Unit printed after the numbers ("", " m").
    unit: &'static str,
    /// "close" within `max(abs, rel |real|)`.
    abs: f64,
    rel: f64,
    /// The words for sim above and below real.
    high: &'static str,
    low: &'static str,
    /// Above this distance, headline numbers that are close still leave the shape off.
    shape: f64,
}

impl Judge {
    /// `what`, printed with `decimals` and `unit`; close within `max(abs, rel |real|)`; `high` and `low` name a
    /// simulated value above and below the real one.
    pub const fn new(
        what: &'static str,
        (decimals, unit): (usize, &'static str),
        (abs, rel): (f64, f64),
        (high, low): (&'static str, &'static str),
    ) -> Self {
        Self {
            what,
            decimals,
            unit,
            abs,
            rel,
            high,
            low,
            shape: f64::INFINITY,
        }
    }

    /// A distance above `tol` makes a "close" verdict say that the distributions still differ.
    pub const fn shape(mut self, tol: f64) -> Self {
        self.shape = tol;
        self
    }

    /// "sim WHAT S vs real R: WORD", WORD "close", `high` or `low`.
    pub fn say(&self, real: Option<f64>, sim: Option<f64>, distance: Option<f64>) -> String {
        let (r, s) = match (real, sim) {
            (Some(r), Some(s)) => (r, s),
            (None, _) => return "n/a: no data in the real tree".into(),
            (_, None) => return "n/a: no data in the simulated tree".into(),
        };
        let word = if (s - r).abs() <= self.abs.max(self.rel * r.abs()) {
            match distance {
                Some(d) if d > self.shape => {
                    format!("close on average, but the shape is off (d {d:.3})")
                }
                _ => "close".into(),
            }
        } else if s > r {
            self.high.into()
        } else {
            self.low.into()
        };
        let (p, u) = (self.decimals, self.unit);
        format!("sim {} {s:.p$}{u} vs real {r:.p$}{u}: {word}", self.what)
    }
}

/// `v` with `decimals` and `unit`, or "-".
pub(super) fn fmt(v: Option<f64>, decimals: usize, unit: &str) -> String {
    v.map_or_else(|| "-".into(), |v| format!("{v:.decimals$}{unit}"))
}

/// One statistic of both trees before its verdict.
pub(super) struct Stat {
    pub key: &'static str,
    pub name: &'static str,
    /// Real and simulated summaries.
    pub summaries: (String, String),
    /// Real and simulated headline numbers.
    pub values: (Option<f64>, Option<f64>),
    pub distance: Option<f64>,
    pub unit: &'static str,
    pub definition: &'static str,
}

impl Stat {
    /// The comparison with `verdict`.
    pub fn verdict(self, verdict: String) -> Comparison {
        Comparison {
            key: self.key.into(),
            name: self.name.into(),
            real: self.summaries.0,
            sim: self.summaries.1,
            real_value: self.values.0,
            sim_value: self.values.1,
            distance: self.distance,
            unit: self.unit.into(),
            definition: self.definition.into(),
            verdict,
        }
    }

    /// The comparison, judged on its headline numbers and distance.
    pub fn judge(self, j: &Judge) -> Comparison {
        let v = j.say(self.values.0, self.values.1, self.distance);
        self.verdict(v)
    }
}
