//! NI / passivity checks, network properties, characteristic loci, winding number and β* for
//! the paper's "mixed" SNI + strictly-passive formation loop (paper Sections IV–V, NI_THEORY
//! §1, §3, §6). Pure computation; `render_table` and `plot` only format results.
//!
//! Methods: SISO channels by the exact polynomial test ([`siso`]), MIMO models by the Hermitian
//! sweep ([`mimo`]) and the grid-free Hamiltonian test ([`hamiltonian`]). The NI-lemma LMI is not
//! offered here: the strict LMI is not an SNI test for relative-degree-2 channels (§1.2). (The
//! Clarabel SDP, behind the `sdp` feature, serves the NI-constrained identification in `ident`.)

pub mod hamiltonian;
pub mod mimo;
pub mod network;
pub mod paper;
pub mod plot;
pub mod siso;

use crate::lti::{LtiError, StateSpace, TransferFunction};
use nalgebra::DMatrix;
use serde::Serialize;
use std::fmt;

pub use mimo::{sweep_ni, sweep_passive, SweepOptions};
pub use network::{
    beta_star_diagonal, channel_margin, k_spectrum, loci_diagonal, real_axis_crossings,
    winding_diagonal, ChannelMargin, ClosedLoopCheck, Crossing, KSpectrum, Loci, WindingOptions,
    WindingReport,
};
pub use siso::{check_ni, check_passive, check_stable};

pub use crate::plant::CHANNEL_NAMES;

/// Errors of the analysis.
#[derive(Debug, Clone, PartialEq)]
pub enum AnalysisError {
    /// Plant and controller channel counts differ, or no channels.
    ChannelCount {
        /// Plant channels given.
        plant: usize,
        /// Controller channels given.
        controller: usize,
        /// Channel names given.
        names: usize,
    },
    /// K = L + P_G is not a usable matrix.
    KMatrix(String),
    /// β not finite and > 0.
    BadBeta(f64),
    /// A loop has a pole on the imaginary axis: the Nyquist contour would need an
    /// indentation, which is not implemented.
    ImaginaryAxisPole {
        /// The channel with the pole.
        channel: String,
    },
    /// The closed loop has an algebraic loop with no solution (I + β d_c d_p K singular).
    IllPosed,
    /// A test's preconditions do not hold (e.g. the Hamiltonian test with singular R).
    NotApplicable(&'static str),
    /// An LTI computation failed.
    Lti(LtiError),
}

impl fmt::Display for AnalysisError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            AnalysisError::ChannelCount { plant, controller, names } => write!(
                f,
                "channel count mismatch: {plant} plant, {controller} controller channels, {names} names (need equal, >= 1)"
            ),
            AnalysisError::KMatrix(s) => write!(f, "L + P_G: {s}"),
            AnalysisError::BadBeta(b) => write!(f, "beta must be finite and > 0, got {b}"),
            AnalysisError::ImaginaryAxisPole { channel } => write!(
                f,
                "channel {channel}: the loop has a pole on the imaginary axis (Nyquist indentation not supported)"
            ),
            AnalysisError::IllPosed => write!(f, "closed loop is ill-posed (I + beta d_c d_p K singular)"),
            AnalysisError::NotApplicable(why) => write!(f, "test not applicable: {why}"),
            AnalysisError::Lti(e) => write!(f, "{e}"),
        }
    }
}

impl std::error::Error for AnalysisError {}

impl From<LtiError> for AnalysisError {
    fn from(e: LtiError) -> Self {
        AnalysisError::Lti(e)
    }
}

/// Which property a report is about.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Property {
    /// All poles in the open left half-plane.
    Stable,
    /// Negative imaginary (NI_THEORY §1.1).
    NegativeImaginary,
    /// Strictly negative imaginary (SNI).
    StrictlyNegativeImaginary,
    /// Positive real (passive).
    Passive,
    /// Strictly positive real (strictly passive).
    StrictlyPassive,
}

/// How a verdict was reached.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Method {
    /// Eigenvalues / polynomial roots.
    Poles,
    /// Sign of −Im[N(jω)D(−jω)] or Re[N(jω)D(−jω)] from its roots (no grid).
    ExactPolynomial,
    /// Hermitian eigenvalue sweep on an adaptive log grid.
    FrequencySweep,
    /// Imaginary-axis eigenvalues of a Hamiltonian plus one sign test per interval (no grid).
    Hamiltonian,
    /// Inherited from the channel property (K ⊗ G with K > 0, NI_THEORY §1.3 item 5).
    Inherited,
}

/// A property verdict with its evidence.
#[derive(Debug, Clone, Serialize)]
pub struct NiReport {
    /// The property tested.
    pub property: Property,
    /// Whether it holds.
    pub verdict: bool,
    /// Frequency (rad/s) of the worst point found (for a failure: inside the failing band).
    pub worst_omega: f64,
    /// λ_min of j(G − G*) (NI/SNI) or G + G* (passivity) at `worst_omega`; for `Stable`,
    /// −max Re(pole).
    pub min_eig: f64,
    /// `min_eig / ‖G(jω)‖` (scale-free; −2 sin(arg G) resp. 2 cos(arg G) for SISO).
    pub min_rel: f64,
    /// How it was decided.
    pub method: Method,
    /// Second-order closed form cross-check (NI/SNI of 2nd-order channels), when applicable.
    pub closed_form: Option<bool>,
    /// Why, in words (e.g. the failing band or pole).
    pub detail: String,
}

/// The five properties of one SISO channel.
#[derive(Debug, Clone, Serialize)]
pub struct PropertySet {
    /// Stability.
    pub stable: NiReport,
    /// Negative imaginary.
    pub ni: NiReport,
    /// Strictly negative imaginary.
    pub sni: NiReport,
    /// Passive (positive real).
    pub passive: NiReport,
    /// Strictly passive.
    pub strictly_passive: NiReport,
}

/// All five properties of a SISO transfer function by the exact tests.
pub fn properties(g: &TransferFunction) -> PropertySet {
    // Poles and zeros once for the three tests (each needs them).
    let pz = siso::PoleZero::of(g);
    let (ni, sni) = siso::check_ni_of(g, &pz);
    let (passive, strictly_passive) = siso::check_passive_of(g, &pz);
    PropertySet {
        stable: siso::check_stable_of(&pz.poles),
        ni,
        sni,
        passive,
        strictly_passive,
    }
}

/// NI (Def. 3) of a SISO channel by the exact polynomial test (python-control style name).
pub fn is_negative_imaginary(g: &TransferFunction) -> NiReport {
    check_ni(g).0
}

/// SNI (Def. 4) of a SISO channel by the exact polynomial test.
pub fn is_strictly_negative_imaginary(g: &TransferFunction) -> NiReport {
    check_ni(g).1
}

/// Passivity / PR (Def. 1) of a SISO channel by the exact polynomial test.
pub fn is_passive(g: &TransferFunction) -> NiReport {
    check_passive(g).0
}

/// Strict passivity (Def. 2: Re G(jω) > 0 at every finite ω) by the exact polynomial test.
pub fn is_strictly_passive(g: &TransferFunction) -> NiReport {
    check_passive(g).1
}

/// Characteristic loci of β K ⊗ diag(L_k) (alias of [`loci_diagonal`]).
pub fn characteristic_loci(
    names: &[String],
    loops: &[TransferFunction],
    k_eigs: &[f64],
    omega: &[f64],
) -> Loci {
    loci_diagonal(names, loops, k_eigs, omega)
}

/// Encirclement count of det(I + β K ⊗ diag(L_k)) (alias of [`winding_diagonal`]).
pub fn encirclements(
    loops: &[TransferFunction],
    k_eigs: &[f64],
    beta: f64,
    opts: &WindingOptions,
) -> WindingReport {
    winding_diagonal(loops, k_eigs, beta, opts)
}

/// Frequency-grid settings of [`analyze`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct OmegaOptions {
    /// Points of the loci (plot) grid.
    pub loci_points: usize,
    /// Grid of the MIMO sweeps.
    pub sweep: SweepOptions,
    /// Grid of the winding count.
    pub winding: WindingOptions,
}

impl Default for OmegaOptions {
    fn default() -> Self {
        OmegaOptions {
            loci_points: 2000,
            sweep: SweepOptions::default(),
            winding: WindingOptions::default(),
        }
    }
}

/// What `offboard analyze` feeds in: diagonal plant Σ and controller Σc channels, K = L + P_G,
/// the network gain β.
#[derive(Debug, Clone)]
pub struct AnalysisInput {
    /// Channel names (x, y, z, roll, pitch, yaw).
    pub names: Vec<String>,
    /// Σ_k per channel.
    pub plant: Vec<TransferFunction>,
    /// Σc_k per channel.
    pub controller: Vec<TransferFunction>,
    /// K = L + P_G (N x N).
    pub k_matrix: DMatrix<f64>,
    /// Network gain β.
    pub beta: f64,
    /// Frequency grids.
    pub omega: OmegaOptions,
}

impl AnalysisInput {
    /// Input with the paper's channel names (x, y, z, roll, pitch, yaw for six channels;
    /// ch1.. otherwise) and default grids.
    pub fn new(
        plant: Vec<TransferFunction>,
        controller: Vec<TransferFunction>,
        k_matrix: DMatrix<f64>,
        beta: f64,
    ) -> Self {
        let names = (0..plant.len())
            .map(|i| {
                if plant.len() == 6 {
                    CHANNEL_NAMES[i].to_string()
                } else {
                    format!("ch{}", i + 1)
                }
            })
            .collect();
        AnalysisInput {
            names,
            plant,
            controller,
            k_matrix,
            beta,
            omega: OmegaOptions::default(),
        }
    }
}

/// Per-channel results.
#[derive(Debug, Clone, Serialize)]
pub struct ChannelReport {
    /// Channel name.
    pub name: String,
    /// Σ_k as text.
    pub plant_tf: String,
    /// Σc_k as text.
    pub controller_tf: String,
    /// Σ_k's five properties.
    pub plant: PropertySet,
    /// Σc_k's five properties.
    pub controller: PropertySet,
    /// Σ_k(0), Σc_k(0).
    pub plant_dc: f64,
    /// Σc_k(0).
    pub controller_dc: f64,
    /// Crossings, gain margin and phase range of the channel's loop Σc_k Σ_k.
    pub margin: ChannelMargin,
}

/// Network-level properties.
#[derive(Debug, Clone, Serialize)]
pub struct NetworkReport {
    /// Eigenvalues of K = L + P_G, ascending.
    pub k_eigenvalues: Vec<f64>,
    /// Property 1: L + P_G > 0.
    pub property1: bool,
    /// Σ(0) > 0 and Σc(0) > 0 (diagonal: every channel DC gain > 0).
    pub plant_dc_positive: bool,
    /// Σc(0) > 0.
    pub controller_dc_positive: bool,
    /// K ⊗ Σ is NI / SNI, inherited from Σ and K > 0 (NI_THEORY §1.3 item 5).
    pub k_kron_plant_ni: bool,
    /// K ⊗ Σ is SNI.
    pub k_kron_plant_sni: bool,
    /// MIMO sweep of the 6×6 diagonal Σ and Σc, a cross-check of the SISO verdicts.
    pub plant_mimo_ni: NiReport,
    /// MIMO sweep: Σ is SNI.
    pub plant_mimo_sni: NiReport,
    /// MIMO sweep: Σc is strictly passive.
    pub controller_mimo_passive: NiReport,
    /// Grid-free Hamiltonian test of the 6×6 Σ (None when not applicable).
    pub plant_hamiltonian_sni: Option<NiReport>,
}

/// Everything `offboard analyze` prints.
#[derive(Debug, Clone, Serialize)]
pub struct AnalysisReport {
    /// Per-channel results.
    pub channels: Vec<ChannelReport>,
    /// Network-level properties.
    pub network: NetworkReport,
    /// First destabilising gain; None = no finite gain margin.
    pub beta_star: Option<f64>,
    /// Channel whose loop sets β*.
    pub critical_channel: Option<String>,
    /// Frequency (rad/s) where it crosses at β*.
    pub critical_omega: Option<f64>,
    /// The scenario's β.
    pub beta: f64,
    /// Winding-number count at the scenario's β.
    pub winding: WindingReport,
    /// The winding count says the closed loop is stable at β.
    pub stable_at_beta: bool,
    /// Winding counts just inside and outside β* (0.99 β*, 1.01 β*).
    pub winding_below_beta_star: Option<WindingReport>,
    /// Count at 1.01 β*.
    pub winding_above_beta_star: Option<WindingReport>,
    /// The loci for plotting (not serialised).
    #[serde(skip)]
    pub loci: Loci,
}

/// Run the whole analysis.
pub fn analyze(input: &AnalysisInput) -> Result<AnalysisReport, AnalysisError> {
    let nch = input.plant.len();
    if nch == 0 || input.controller.len() != nch || input.names.len() != nch {
        return Err(AnalysisError::ChannelCount {
            plant: nch,
            controller: input.controller.len(),
            names: input.names.len(),
        });
    }
    if !(input.beta.is_finite() && input.beta > 0.0) {
        return Err(AnalysisError::BadBeta(input.beta));
    }
    let ks = k_spectrum(&input.k_matrix)?;
    let lambda_max = *ks.eigenvalues.last().unwrap_or(&0.0);
    let loops: Vec<TransferFunction> = input
        .plant
        .iter()
        .zip(&input.controller)
        .map(|(g, n)| n.series(g))
        .collect();

    // Each loop's poles and zeros once, for the pole check, its margin, the winding grid and
    // the open-loop RHP count.
    let loop_pz: Vec<siso::PoleZero> = loops.iter().map(siso::PoleZero::of).collect();
    for (name, pz) in input.names.iter().zip(&loop_pz) {
        if !siso::classify_pole_list(&pz.poles).axis.is_empty() {
            return Err(AnalysisError::ImaginaryAxisPole {
                channel: name.clone(),
            });
        }
    }

    let mut channels = Vec::with_capacity(nch);
    for (k, l) in loops.iter().enumerate() {
        let (g, n) = (&input.plant[k], &input.controller[k]);
        channels.push(ChannelReport {
            name: input.names[k].clone(),
            plant_tf: g.to_string(),
            controller_tf: n.to_string(),
            plant: properties(g),
            controller: properties(n),
            plant_dc: g.dc_gain(),
            controller_dc: n.dc_gain(),
            margin: network::channel_margin_of(&input.names[k], l, &loop_pz[k]),
        });
    }

    let plant_ss = StateSpace::block_diag(
        &input
            .plant
            .iter()
            .map(|g| g.to_state_space())
            .collect::<Vec<_>>(),
    )?;
    let ctrl_ss = StateSpace::block_diag(
        &input
            .controller
            .iter()
            .map(|g| g.to_state_space())
            .collect::<Vec<_>>(),
    )?;
    // Eigenvalues of each A once for the sweeps' bands, their stability checks and the
    // Hamiltonian test.
    let plant_poles = mimo::Poles::of(&plant_ss);
    let ctrl_poles = mimo::Poles::of(&ctrl_ss);
    let (pm_ni, pm_sni) = mimo::sweep_ni_of(&plant_ss, &plant_poles, &input.omega.sweep);
    let (cm_pr, _) = mimo::sweep_passive_of(&ctrl_ss, &ctrl_poles, &input.omega.sweep);
    let plant_ni = channels.iter().all(|c| c.plant.ni.verdict);
    let plant_sni = channels.iter().all(|c| c.plant.sni.verdict);
    let network = NetworkReport {
        k_eigenvalues: ks.eigenvalues.clone(),
        property1: ks.property1,
        plant_dc_positive: channels.iter().all(|c| c.plant_dc > 0.0),
        controller_dc_positive: channels.iter().all(|c| c.controller_dc > 0.0),
        k_kron_plant_ni: ks.property1 && plant_ni,
        k_kron_plant_sni: ks.property1 && plant_sni,
        plant_mimo_ni: pm_ni,
        plant_mimo_sni: pm_sni,
        controller_mimo_passive: cm_pr,
        plant_hamiltonian_sni: hamiltonian::hamiltonian_ni_of(
            &plant_ss,
            &plant_poles,
            input.omega.sweep.rel_tol,
        )
        .ok()
        .map(|h| h.sni),
    };

    let margins: Vec<ChannelMargin> = channels.iter().map(|c| c.margin.clone()).collect();
    let bs = if ks.property1 {
        beta_star_diagonal(&margins, lambda_max)
    } else {
        None
    };
    let (beta_star, critical_channel, critical_omega) = match bs {
        Some((b, i)) => (
            Some(b),
            Some(input.names[i].clone()),
            margins[i].critical.map(|c| c.omega),
        ),
        None => (None, None, None),
    };
    let wopt = &input.omega.winding;
    // The three counts (β, 0.99 β*, 1.01 β*), each from the factors' Routh arrays.
    let betas: Vec<f64> = match beta_star {
        Some(b) => vec![input.beta, 0.99 * b, 1.01 * b],
        None => vec![input.beta],
    };
    let mut counts =
        network::winding_diagonal_betas(&loops, &loop_pz, &ks.eigenvalues, &betas, wopt)
            .into_iter();
    let winding = counts
        .next()
        .unwrap_or_else(|| unreachable!("one report per beta"));
    let (below, above) = (counts.next(), counts.next());

    // Loci grid: the winding band, log-spaced.
    let grid = network::winding_grid_of(&loop_pz, wopt);
    let (lo, hi) = (grid[1], grid[grid.len() - 2]);
    let omega = network::log_grid(lo, hi, input.omega.loci_points);
    let loci = loci_diagonal(&input.names, &loops, &ks.eigenvalues, &omega);

    Ok(AnalysisReport {
        channels,
        network,
        beta_star,
        critical_channel,
        critical_omega,
        beta: input.beta,
        stable_at_beta: winding.stable && ks.property1,
        winding,
        winding_below_beta_star: below,
        winding_above_beta_star: above,
        loci,
    })
}

fn yn(b: bool) -> &'static str {
    if b {
        "yes"
    } else {
        "no"
    }
}

fn fmt_opt(v: Option<f64>, prec: usize) -> String {
    match v {
        Some(x) => format!("{x:.prec$}"),
        None => "inf".into(),
    }
}

/// Readable, aligned text report.
pub fn render_table(r: &AnalysisReport) -> String {
    let mut s = String::new();
    let line = |s: &mut String, t: String| {
        s.push_str(&t);
        s.push('\n');
    };
    line(
        &mut s,
        "Channel properties (exact polynomial test). Evidence for NI: ω where -sin(arg G) is"
            .into(),
    );
    line(
        &mut s,
        "smallest (or, if NI fails, where j(G-G*) is most negative) and λ_min/|G| there.".into(),
    );
    line(
        &mut s,
        format!(
            "{:<6} {:<10} {:>6} {:>4} {:>4} {:>4} {:>4}  {:>11} {:>11} {:>10}  {}",
            "chan",
            "part",
            "stable",
            "NI",
            "SNI",
            "PR",
            "SP",
            "DC gain",
            "NI worst ω",
            "λ_min/|G|",
            "2nd-order form (NI,SNI)"
        ),
    );
    for c in &r.channels {
        for (part, p, dc) in [
            ("plant", &c.plant, c.plant_dc),
            ("controller", &c.controller, c.controller_dc),
        ] {
            line(
                &mut s,
                format!(
                    "{:<6} {:<10} {:>6} {:>4} {:>4} {:>4} {:>4}  {:>11.4e} {:>11.4e} {:>10.2e}  {}",
                    c.name,
                    part,
                    yn(p.stable.verdict),
                    yn(p.ni.verdict),
                    yn(p.sni.verdict),
                    yn(p.passive.verdict),
                    yn(p.strictly_passive.verdict),
                    dc,
                    p.ni.worst_omega,
                    p.ni.min_rel,
                    match (p.ni.closed_form, p.sni.closed_form) {
                        (Some(a), Some(b)) => format!("{},{}", yn(a), yn(b)),
                        _ => "-".into(),
                    }
                ),
            );
        }
    }
    line(&mut s, String::new());
    line(
        &mut s,
        "Loops L_k = Σc_k Σ_k: negative-real-axis crossings (exact)".into(),
    );
    line(
        &mut s,
        format!(
            "{:<6} {:>12} {:>16} {:>14} {:>12} {:>22}",
            "chan", "L(0)", "phase [deg]", "ω_cross", "Re L", "gain margin"
        ),
    );
    for c in &r.channels {
        let m = &c.margin;
        line(
            &mut s,
            format!(
                "{:<6} {:>12.4e} {:>7.1}..{:>7.1} {:>14} {:>12} {:>22}",
                m.channel,
                m.loop_dc,
                m.phase_min_deg,
                m.phase_max_deg,
                m.critical
                    .map_or("none".into(), |c| format!("{:.4}", c.omega)),
                m.critical.map_or("-".into(), |c| format!("{:.4e}", c.re)),
                fmt_opt(m.gain_margin, 2)
            ),
        );
    }
    line(&mut s, String::new());
    let n = &r.network;
    line(
        &mut s,
        format!(
            "eig(L + P_G):      {}",
            n.k_eigenvalues
                .iter()
                .map(|x| format!("{x:.4}"))
                .collect::<Vec<_>>()
                .join(", ")
        ),
    );
    line(&mut s, format!("Property 1 (L+P>0): {}", yn(n.property1)));
    line(
        &mut s,
        format!(
            "Σ(0) > 0: {}   Σc(0) > 0: {}",
            yn(n.plant_dc_positive),
            yn(n.controller_dc_positive)
        ),
    );
    line(
        &mut s,
        format!(
            "K ⊗ Σ NI: {}   SNI: {}   (inherited, NI_THEORY §1.3.5)",
            yn(n.k_kron_plant_ni),
            yn(n.k_kron_plant_sni)
        ),
    );
    line(
        &mut s,
        format!(
            "MIMO sweep Σ: NI {} SNI {} (min rel λ {:.3e} at ω {:.3e});  Σc passive {}",
            yn(n.plant_mimo_ni.verdict),
            yn(n.plant_mimo_sni.verdict),
            n.plant_mimo_sni.min_rel,
            n.plant_mimo_sni.worst_omega,
            yn(n.controller_mimo_passive.verdict)
        ),
    );
    if let Some(h) = &n.plant_hamiltonian_sni {
        line(
            &mut s,
            format!("Hamiltonian test Σ: SNI {}  ({})", yn(h.verdict), h.detail),
        );
    }
    line(&mut s, String::new());
    line(
        &mut s,
        format!(
            "beta* = {}   critical channel: {}   at ω = {} rad/s",
            fmt_opt(r.beta_star, 4),
            r.critical_channel.clone().unwrap_or_else(|| "-".into()),
            fmt_opt(r.critical_omega, 4)
        ),
    );
    let w = &r.winding;
    line(
        &mut s,
        format!(
            "beta = {}: N_ccw = {}, P_open = {}, Z = {} -> {}   ({})",
            r.beta,
            w.n_ccw,
            w.p_open,
            w.z_closed,
            if r.stable_at_beta {
                "STABLE"
            } else {
                "UNSTABLE"
            },
            if w.exact {
                format!(
                    "Routh arrays of {} factors, smallest factor {:.3e}",
                    r.network.k_eigenvalues.len() * r.channels.len(),
                    w.min_factor_abs
                )
            } else {
                format!("{} sampled evaluations", w.evaluations)
            }
        ),
    );
    if let (Some(b), Some(a)) = (&r.winding_below_beta_star, &r.winding_above_beta_star) {
        line(
            &mut s,
            format!(
                "check: Z(0.99 beta*) = {}, Z(1.01 beta*) = {}",
                b.z_closed, a.z_closed
            ),
        );
    }
    s
}
