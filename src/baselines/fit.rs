//! What every baseline fit is, whichever form made it: its models' labels per sample,
//! the switches between them and the trace they make. The forms (`lgs`, `cgmm`) and the
//! timeline all read these; none of them reads another for them.

#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum Form {
    Cgmm,
    NextState,
    Velocity,
}

impl std::str::FromStr for Form {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "cgmm" => Ok(Form::Cgmm),
            "next-state" => Ok(Form::NextState),
            "velocity" => Ok(Form::Velocity),
            _ => Err(format!("unknown form '{s}' (cgmm, next-state, velocity)")),
        }
    }
}

#[derive(Debug, Clone, serde::Serialize)]
pub struct LgsFit {
    pub form: Form,
    /// Models chosen by BIC.
    pub k: usize,
    /// BIC for K = 1, 2, ... (lower is better).
    pub bic: Vec<f64>,
    /// Model of each regression sample (sample t of the demo for t >= `first`).
    pub labels: Vec<usize>,
    pub first: usize,
    /// Samples where the model changes.
    pub boundaries: Vec<usize>,
    /// How the fit departed from its settings, when it did.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub note: Option<String>,
}

impl LgsFit {
    /// The models in the order they take over (each run of one model once).
    pub fn trace(&self) -> Vec<usize> {
        let mut trace: Vec<usize> = Vec::new();
        for &l in &self.labels {
            if trace.last() != Some(&l) {
                trace.push(l);
            }
        }
        trace
    }

    /// Each model's segments as (first sample, model), for a timeline.
    pub fn segments(&self) -> Vec<(usize, usize)> {
        segments_of(&self.labels, self.first)
    }
}

/// Models renumbered in the order they first take over: the labels, the original model
/// of each new number, and the samples where the model changes (label i is sample
/// i + `first`).
pub fn by_first_appearance(raw: &[usize], first: usize) -> (Vec<usize>, Vec<usize>, Vec<usize>) {
    let mut order: Vec<usize> = Vec::new();
    for &l in raw {
        if !order.contains(&l) {
            order.push(l);
        }
    }
    let labels: Vec<usize> = raw
        .iter()
        .map(|l| order.iter().position(|o| o == l).expect("listed"))
        .collect();
    let boundaries = (1..labels.len())
        .filter(|&i| labels[i] != labels[i - 1])
        .map(|i| i + first)
        .collect();
    (labels, order, boundaries)
}

/// Segments of a per-sample label sequence starting at sample `first`.
pub fn segments_of(labels: &[usize], first: usize) -> Vec<(usize, usize)> {
    let mut out: Vec<(usize, usize)> = Vec::new();
    for (i, &l) in labels.iter().enumerate() {
        if out.last().is_none_or(|s| s.1 != l) {
            out.push((first + i, l));
        }
    }
    out
}
