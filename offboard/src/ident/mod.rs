//! NI-constrained identification (paper §III-D, NI_THEORY §2): per channel, A and C by MOESP,
//! A = logm(A_d)/Ts (seconds), B by least squares under the NI lemma B = −A Y Cᵀ,
//! Y ≻ 0, AY + YAᵀ ⪯ 0 (Clarabel SDP; SISO second order also by the exact closed form), fit %
//! on estimation and validation data, and the model file `offboard identify` writes.
//!
//! Pure: data in, models out. The flight that produces the data is in [`crate::runtime::identify`].

pub mod linalg;
pub mod moesp;
pub mod ni_fit;
pub mod report;

use crate::analysis::{self, PropertySet};
use crate::lti::{LtiError, StateSpace, TransferFunction};
use nalgebra::{Complex, DMatrix, DVector};
pub use ni_fit::{Data, Face};
use serde::Serialize;
use std::fmt;

/// Identification failures.
#[derive(Debug, Clone, PartialEq)]
pub enum IdentError {
    /// Unusable data or options (lengths, order, sample time).
    Data(String),
    /// A factorisation or solve failed.
    Numerical(String),
    /// The matrix logarithm of A_d does not exist or did not converge.
    Logm(String),
    /// The conic solver failed.
    Solver(String),
    /// This needs the Clarabel SDP, which the build leaves out (cargo feature `sdp`): what asked.
    NeedsSdp(String),
}

/// The command that builds the SDP backend in (named by every [`IdentError::NeedsSdp`]).
pub const SDP_BUILD_COMMAND: &str = "cargo build --release --features offboard/sdp";

impl fmt::Display for IdentError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            IdentError::Data(s) => write!(f, "identification data: {s}"),
            IdentError::Numerical(s) => write!(f, "identification numerics: {s}"),
            IdentError::Logm(s) => write!(f, "matrix logarithm of A_d: {s}"),
            IdentError::Solver(s) => write!(f, "NI-constrained fit: {s}"),
            IdentError::NeedsSdp(s) => write!(
                f,
                "{s} needs the SDP solver, which this build leaves out (cargo feature `sdp`, needs libopenblas-dev): rebuild with `{SDP_BUILD_COMMAND}`"
            ),
        }
    }
}

impl std::error::Error for IdentError {}

impl From<LtiError> for IdentError {
    fn from(e: LtiError) -> Self {
        IdentError::Numerical(e.to_string())
    }
}

/// How B is found.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum BMethod {
    /// SISO second order: the closed form (§2.4), cross-checked by the SDP; otherwise the SDP.
    Auto,
    /// Always the Clarabel SDP (§2.3).
    Sdp,
    /// No NI constraint (ordinary least squares) — for comparison only.
    Unconstrained,
}

/// Settings of the estimation.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct FitOptions {
    /// Model order n (default 2, as (13)–(18)).
    pub order: usize,
    /// Block rows of the MOESP Hankel matrices.
    pub block_rows: usize,
    /// Fit a constant output offset (hover bias) alongside x0.
    pub offset: bool,
    /// How B is fitted (closed form, SDP, or chosen automatically).
    pub method: BMethod,
}

impl Default for FitOptions {
    fn default() -> Self {
        FitOptions {
            order: 2,
            block_rows: 20,
            offset: true,
            method: BMethod::Auto,
        }
    }
}

/// One identified channel.
#[derive(Debug, Clone)]
pub struct ChannelFit {
    /// Channel name.
    pub name: String,
    /// Sample period of the data (s).
    pub ts: f64,
    /// Continuous-time model (A, B, C, D = 0).
    pub ss: StateSpace,
    /// The model as a transfer function.
    pub tf: TransferFunction,
    /// NI certificate Y (B = −A Y Cᵀ) and its relative residual ‖B + AYCᵀ‖/‖B‖.
    pub y_cert: Option<DMatrix<f64>>,
    /// Relative residual of the certificate.
    pub cert_residual: Option<f64>,
    /// The unconstrained least-squares model (what the data says without the NI prior).
    pub unconstrained_tf: TransferFunction,
    /// The SISO closed form's numerator and face, when it was used.
    pub closed_form: Option<(f64, f64, Face)>,
    /// max |Δ numerator coefficient| between the closed form and the SDP (cross-check).
    pub sdp_vs_closed_form: Option<f64>,
    /// Singular values of L22 (order evidence).
    pub singular_values: Vec<f64>,
    /// Fit on the estimation data (%, 100 = exact).
    pub fit_estimation: f64,
    /// Fit on the validation data (%), when there is validation data.
    pub fit_validation: Option<f64>,
    /// rms of y - ŷ on the estimation data.
    pub rms_residual: f64,
    /// Estimated initial state and offset on the estimation data (for the plot).
    rest: DVector<f64>,
}

/// NRMSE fit in percent: 100 (1 − ‖y − ŷ‖ / ‖y − mean y‖).
pub fn fit_percent(y: &[f64], yhat: &[f64]) -> f64 {
    let n = y.len().min(yhat.len());
    if n == 0 {
        return f64::NAN;
    }
    let mean = y[..n].iter().sum::<f64>() / n as f64;
    let num: f64 = y[..n]
        .iter()
        .zip(yhat)
        .map(|(a, b)| (a - b).powi(2))
        .sum::<f64>()
        .sqrt();
    let den: f64 = y[..n]
        .iter()
        .map(|a| (a - mean).powi(2))
        .sum::<f64>()
        .sqrt();
    100.0 * (1.0 - num / den.max(1e-300))
}

/// SISO state space to N/D (Faddeev–LeVerrier: adj(sI − A) = Σ M_k s^{n−k}).
///
/// # Errors
/// [`IdentError::Data`] unless SISO.
pub fn ss_to_tf(ss: &StateSpace) -> Result<TransferFunction, IdentError> {
    if ss.n_inputs() != 1 || ss.n_outputs() != 1 {
        return Err(IdentError::Data("ss_to_tf needs a SISO system".into()));
    }
    let n = ss.n_states();
    let a = &ss.a;
    let id = DMatrix::<f64>::identity(n, n);
    let mut den = vec![1.0];
    let mut mk = DMatrix::<f64>::zeros(n, n);
    let mut num = Vec::with_capacity(n);
    let mut coef = 1.0;
    for k in 1..=n {
        mk = a * &mk + &id * coef;
        num.push((&ss.c * &mk * &ss.b)[(0, 0)]);
        coef = -(a * &mk).trace() / k as f64;
        den.push(coef);
    }
    let d = ss.d[(0, 0)];
    let mut full = vec![d];
    for (k, v) in num.iter().enumerate() {
        full.push(v + d * den[k + 1]);
    }
    Ok(TransferFunction::new(full, den)?)
}

/// Round-off in the state-space → N/D conversion leaves numerator coefficients like −4e-16
/// where the fit put an exact 0 (an active b1 ≥ 0); set those below 1e-12 of the largest to 0.
fn clean_tf(tf: &TransferFunction) -> Result<TransferFunction, IdentError> {
    let big = tf.num.iter().fold(0.0f64, |m, v| m.max(v.abs()));
    let num = tf
        .num
        .iter()
        .map(|&v| if v.abs() < 1e-12 * big { 0.0 } else { v })
        .collect();
    Ok(TransferFunction::new(num, tf.den.clone())?)
}

/// Identify one SISO channel from estimation data (and validate on `val`, a square wave of a
/// period not used for estimation). `ts` in seconds.
///
/// # Errors
/// [`IdentError`] from MOESP, the logarithm or the B step.
pub fn identify_channel(
    name: &str,
    est: &Data,
    val: Option<&Data>,
    ts: f64,
    opts: &FitOptions,
) -> Result<ChannelFit, IdentError> {
    if est.u.ncols() != 1 || est.y.ncols() != 1 {
        return Err(IdentError::Data(
            "one input and one output per channel".into(),
        ));
    }
    let mo = moesp::moesp(&est.u, &est.y, opts.order, opts.block_rows, ts)?;
    let (a, ad, c) = (&mo.a, &mo.ad, &mo.c);
    let n = a.nrows();
    let reg = ni_fit::regressors(a, ad, c, est, opts.offset)?;
    let unc = ni_fit::fit_unconstrained(&reg, n, 1)?;
    let zero_d = DMatrix::zeros(1, 1);
    let unconstrained_ss = StateSpace::new(a.clone(), unc.b.clone(), c.clone(), zero_d.clone())?;
    let unconstrained_tf = ss_to_tf(&unconstrained_ss)?;
    let mut closed_form = None;
    let mut sdp_vs_closed_form = None;
    // The closed form needs n = 2 and a Hurwitz A; otherwise (or if it fails) the SDP decides.
    let cf_first = match opts.method {
        BMethod::Auto if n == 2 => ni_fit::fit_ni_closed_form(a, ad, c, est, ts, opts.offset).ok(),
        _ => None,
    };
    let (fit, y_cert, cert_residual) = match (opts.method, cf_first) {
        (BMethod::Unconstrained, _) => (unc.clone(), None, None),
        (BMethod::Sdp, _) => {
            let f = ni_fit::fit_ni_sdp(a, c, &reg, 1)?;
            let y = f.y_cert.clone();
            let r = y
                .as_ref()
                .map(|y| (&f.b + a * y * c.transpose()).norm() / f.b.norm().max(1e-300));
            (f, y, r)
        }
        (BMethod::Auto, Some(cf)) => {
            closed_form = Some((cf.b1, cf.b0, cf.face));
            // The cross-check needs the SDP; a build without it (feature `sdp`) skips it.
            if let Ok(sdp) = ni_fit::fit_ni_sdp(a, c, &reg, 1) {
                let t1 = ss_to_tf(&StateSpace::new(
                    a.clone(),
                    cf.fit.b.clone(),
                    c.clone(),
                    zero_d.clone(),
                )?)?;
                let t2 = ss_to_tf(&StateSpace::new(
                    a.clone(),
                    sdp.b.clone(),
                    c.clone(),
                    zero_d.clone(),
                )?)?;
                let d = t1
                    .num_padded()
                    .iter()
                    .zip(t2.num_padded())
                    .map(|(x, y)| (x - y).abs())
                    .fold(0.0, f64::max);
                sdp_vs_closed_form = Some(d);
            }
            // Exact without a solver for n = 2; the SDP only if that finds none.
            let (y, r) = match ni_fit::certificate_siso2(a, &cf.fit.b, c)
                .ok_or(())
                .or_else(|()| ni_fit::certificate(a, &cf.fit.b, c))
            {
                Ok((y, r)) => (Some(y), Some(r)),
                Err(_) => (None, None),
            };
            (cf.fit, y, r)
        }
        (BMethod::Auto, None) => {
            let f = ni_fit::fit_ni_sdp(a, c, &reg, 1)?;
            let y = f.y_cert.clone();
            let r = y
                .as_ref()
                .map(|y| (&f.b + a * y * c.transpose()).norm() / f.b.norm().max(1e-300));
            (f, y, r)
        }
    };
    let ss = StateSpace::new(a.clone(), fit.b.clone(), c.clone(), zero_d)?;
    let tf = match closed_form {
        // The closed form knows its numerator exactly (b1 = 0 on its face, not −4e-16).
        Some((b1, b0, _)) => {
            TransferFunction::new(vec![b1, b0], vec![1.0, -a.trace(), a.determinant()])?
        }
        None => clean_tf(&ss_to_tf(&ss)?)?,
    };
    let yhat = predict(&ss, ad, est, opts.offset, Some(&fit.rest))?;
    let y: Vec<f64> = est.y.column(0).iter().copied().collect();
    let fit_estimation = fit_percent(&y, &yhat);
    let fit_validation = match val {
        Some(v) => {
            let yv: Vec<f64> = v.y.column(0).iter().copied().collect();
            Some(fit_percent(&yv, &predict(&ss, ad, v, opts.offset, None)?))
        }
        None => None,
    };
    Ok(ChannelFit {
        name: name.to_string(),
        ts,
        ss,
        tf,
        y_cert,
        cert_residual,
        unconstrained_tf,
        closed_form,
        sdp_vs_closed_form,
        singular_values: mo.singular_values,
        fit_estimation,
        fit_validation,
        rms_residual: fit.rms_residual,
        rest: fit.rest,
    })
}

/// Model output on `data`: the forced response of the ZOH-sampled model plus x0 (and offset),
/// either given (`rest`) or re-estimated by least squares on this data (validation: the
/// initial condition is not part of the model).
fn predict(
    ss: &StateSpace,
    ad: &DMatrix<f64>,
    data: &Data,
    offset: bool,
    rest: Option<&DVector<f64>>,
) -> Result<Vec<f64>, IdentError> {
    let reg = ni_fit::regressors(&ss.a, ad, &ss.c, data, offset)?;
    let forced = &reg.phi_b * DVector::from_column_slice(ss.b.as_slice());
    let rest = match rest {
        Some(r) => r.clone(),
        None => linalg::lstsq(&reg.phi_rest, &(&reg.y - &forced))?,
    };
    let yhat = forced + &reg.phi_rest * rest;
    Ok(yhat.iter().copied().collect())
}

impl ChannelFit {
    /// Model output on the estimation data (x0/offset as estimated) or on other data
    /// (x0/offset re-estimated).
    ///
    /// # Errors
    /// As [`identify_channel`].
    pub fn predict(&self, data: &Data, estimation: bool) -> Result<Vec<f64>, IdentError> {
        let ad = self.ss.discretize_zoh(self.ts)?.ad;
        let offset = self.rest.len() > self.ss.n_states();
        predict(
            &self.ss,
            &ad,
            data,
            offset,
            if estimation { Some(&self.rest) } else { None },
        )
    }

    /// Poles of the model.
    pub fn poles(&self) -> Vec<Complex<f64>> {
        self.ss.poles()
    }

    /// The exact SISO property tests of [`analysis::properties`] on the model.
    pub fn properties(&self) -> PropertySet {
        analysis::properties(&self.tf)
    }
}
