//! Sweep parameters: `--param NAME=VALUES` parsed into a [`Param`] and its values, the grid
//! product of several, and how one grid point is written into the scenario's TOML table
//! (so the ordinary two-stage validation of `scenario.rs` checks every variant).

use crate::scenario::bounds;
use std::fmt;

/// A quantity a sweep can vary.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Param {
    /// The network gain beta of (19) (`controller.beta`).
    Beta,
    /// Scale of the controller channels Sigma_c: every channel (`None`) or one (index 0..6).
    GainScale(Option<usize>),
    /// Injected datagram loss on every sitl link, percent (`plant.sitl.link_loss_pct`).
    LinkLoss,
    /// Injected one-way latency, ms (`plant.sitl.link_latency_ms`).
    LinkLatency,
    /// Injected jitter, ms (`plant.sitl.link_jitter_ms`).
    LinkJitter,
    /// Steady wind, NED axis 0..3, m/s (`plant.sitl.wind_ned_mps[axis]`).
    Wind(usize),
    /// The true plant's mass over the SMC's model mass (`plant.sitl.mass_scale`, SIM_MASS_SCALE).
    MassScale,
    /// The same for the inertia (`plant.sitl.inertia_scale`, SIM_INERT_SCALE).
    InertiaScale,
    /// Sensor profile of every vehicle (`plant.sitl.profile`), by sitl's SIM_SENS_PROF code:
    /// 0 ideal, 1 vision, 2 gnss (a sweep value is a number; the names are accepted).
    Profile,
}

/// Sensor profile names by SIM_SENS_PROF code.
pub const PROFILES: [&str; 3] = ["ideal", "vision", "gnss"];

// The gain_<channel> names are the plant's channel names.
use crate::plant::CHANNEL_NAMES as CHANNELS;

impl Param {
    /// Parse a parameter name; names that are known but not available say why.
    ///
    /// # Errors
    /// A message naming the parameter and the accepted names.
    pub fn parse(name: &str) -> Result<Param, String> {
        let p = match name {
            "beta" => Param::Beta,
            "gain" => Param::GainScale(None),
            "loss" | "link_loss" => Param::LinkLoss,
            "latency" | "link_latency" => Param::LinkLatency,
            "jitter" | "link_jitter" => Param::LinkJitter,
            "wind" | "wind_n" => Param::Wind(0),
            "wind_e" => Param::Wind(1),
            "wind_d" => Param::Wind(2),
            "mass" | "mass_scale" => Param::MassScale,
            "inertia" | "inertia_scale" => Param::InertiaScale,
            "profile" | "sensor" | "sensor_profile" => Param::Profile,
            other => match other.strip_prefix("gain_").and_then(|c| CHANNELS.iter().position(|&n| n == c)) {
                Some(c) => Param::GainScale(Some(c)),
                None => {
                    return Err(format!(
                        "--param {other}: unknown parameter; use beta, gain, gain_x..gain_yaw, loss, latency, jitter, wind (= wind_n), wind_e, wind_d, mass, inertia, profile"
                    ))
                }
            },
        };
        Ok(p)
    }

    /// The canonical name (sweep.json / sweep.csv column).
    pub fn name(self) -> String {
        match self {
            Param::Beta => "beta".into(),
            Param::GainScale(None) => "gain".into(),
            Param::GainScale(Some(c)) => format!("gain_{}", CHANNELS[c]),
            Param::LinkLoss => "loss".into(),
            Param::LinkLatency => "latency".into(),
            Param::LinkJitter => "jitter".into(),
            Param::Wind(a) => ["wind_n", "wind_e", "wind_d"][a].into(),
            Param::MassScale => "mass".into(),
            Param::InertiaScale => "inertia".into(),
            Param::Profile => "profile".into(),
        }
    }

    /// Unit shown on axes.
    pub fn unit(self) -> &'static str {
        match self {
            Param::Beta
            | Param::GainScale(_)
            | Param::MassScale
            | Param::InertiaScale
            | Param::Profile => "",
            Param::LinkLoss => "%",
            Param::LinkLatency | Param::LinkJitter => "ms",
            Param::Wind(_) => "m/s",
        }
    }

    /// Only meaningful for a SITL fleet.
    pub fn sitl_only(self) -> bool {
        matches!(
            self,
            Param::LinkLoss
                | Param::LinkLatency
                | Param::LinkJitter
                | Param::Wind(_)
                | Param::MassScale
                | Param::InertiaScale
                | Param::Profile
        )
    }

    fn check(self, v: f64) -> Result<(), String> {
        let ok = match self {
            Param::Beta | Param::GainScale(_) => v.is_finite() && v > 0.0 && v <= bounds::MAX_GAIN,
            Param::LinkLoss => v.is_finite() && (0.0..=100.0).contains(&v),
            Param::LinkLatency | Param::LinkJitter => {
                v.is_finite() && (0.0..=bounds::MAX_LINK_MS).contains(&v)
            }
            Param::Wind(_) => v.is_finite() && v.abs() <= bounds::MAX_WIND_MPS,
            Param::MassScale | Param::InertiaScale => v.is_finite() && (0.1..=10.0).contains(&v),
            Param::Profile => v.fract() == 0.0 && (0.0..PROFILES.len() as f64).contains(&v),
        };
        if ok {
            Ok(())
        } else {
            let want = match self {
                Param::Beta | Param::GainScale(_) => "a finite number > 0, at most 1000000",
                Param::LinkLoss => "a percentage in 0..100",
                Param::LinkLatency | Param::LinkJitter => {
                    "a finite number of ms >= 0, at most 60000"
                }
                Param::Wind(_) => "m/s in -100..100 (sitl's WIND_* range)",
                Param::MassScale | Param::InertiaScale => {
                    "a scale in 0.1..10 (sitl's SIM_*_SCALE range)"
                }
                Param::Profile => {
                    "a sensor profile: ideal, vision, gnss (or its SIM_SENS_PROF code 0, 1, 2)"
                }
            };
            Err(format!(
                "--param {}: value {v}: must be {want}",
                self.name()
            ))
        }
    }
}

impl fmt::Display for Param {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.name())
    }
}

/// One `--param` argument: a parameter and its values in the order given.
#[derive(Debug, Clone, PartialEq)]
pub struct Axis {
    /// The parameter.
    pub param: Param,
    /// Its values, in the order given.
    pub values: Vec<f64>,
}

fn number(s: &str, whole: &str) -> Result<f64, String> {
    s.trim()
        .parse::<f64>()
        .map_err(|_| format!("--param {whole}: {s:?} is not a number"))
}

/// Parse `NAME=VALUES`: a list `beta=0.5,1,2`, or a range `beta=LO:HI:N`, N points from LO to
/// HI inclusive, evenly spaced (N >= 2).
///
/// # Errors
/// A message naming the argument and what is wrong with it.
pub fn parse_axis(arg: &str) -> Result<Axis, String> {
    let (name, values) = arg.split_once('=').ok_or_else(|| {
        format!("--param {arg}: expected NAME=VALUES (e.g. beta=0.5,1,2 or beta=0.5:4:8)")
    })?;
    let param = Param::parse(name.trim())?;
    let values = if values.contains(':') {
        let parts: Vec<&str> = values.split(':').collect();
        let [lo, hi, n] = parts[..] else {
            return Err(format!(
                "--param {arg}: a range is LO:HI:N (N points, both ends included)"
            ));
        };
        let (lo, hi) = (number(lo, arg)?, number(hi, arg)?);
        let n: usize = n
            .trim()
            .parse()
            .map_err(|_| format!("--param {arg}: N = {n:?} is not a whole number"))?;
        if !(2..=bounds::MAX_SWEEP_VALUES).contains(&n) {
            return Err(format!(
                "--param {arg}: N = {n}: a range needs 2..={} points",
                bounds::MAX_SWEEP_VALUES
            ));
        }
        if !(lo.is_finite() && hi.is_finite() && hi > lo) {
            return Err(format!("--param {arg}: a range needs finite LO < HI"));
        }
        (0..n)
            .map(|k| lo + (hi - lo) * k as f64 / (n - 1) as f64)
            .collect()
    } else {
        values
            .split(',')
            .map(|s| match PROFILES.iter().position(|p| *p == s.trim()) {
                Some(code) if param == Param::Profile => Ok(code as f64),
                _ if param == Param::Profile && s.trim().parse::<f64>().is_err() => Err(format!(
                    "--param {arg}: {s:?} is not a sensor profile (ideal, vision, gnss)"
                )),
                _ => number(s, arg),
            })
            .collect::<Result<Vec<f64>, String>>()?
    };
    if values.is_empty() {
        return Err(format!("--param {arg}: no values"));
    }
    if values.len() > bounds::MAX_SWEEP_VALUES {
        return Err(format!(
            "--param {name}: {} values: at most {} per --param",
            values.len(),
            bounds::MAX_SWEEP_VALUES
        ));
    }
    for &v in &values {
        param.check(v)?;
    }
    Ok(Axis { param, values })
}

/// A grid point: one value per axis, in axis order.
pub type Point = Vec<(Param, f64)>;

/// The product of the axes (the last axis varies fastest). Duplicate parameters are refused.
///
/// # Errors
/// A message naming the parameter given twice.
pub fn product(axes: &[Axis]) -> Result<Vec<Point>, String> {
    for (k, a) in axes.iter().enumerate() {
        if axes[..k].iter().any(|b| b.param == a.param) {
            return Err(format!("--param {}: given twice", a.param));
        }
    }
    let mut points: Vec<Point> = vec![Vec::new()];
    for a in axes {
        points = points
            .into_iter()
            .flat_map(|p| {
                a.values.iter().map(move |&v| {
                    let mut q = p.clone();
                    q.push((a.param, v));
                    q
                })
            })
            .collect();
    }
    Ok(points)
}

/// `name=value` pairs as `--param` arguments that reproduce the point exactly (shortest
/// round-trip formatting of f64).
pub fn point_args(point: &[(Param, f64)]) -> Vec<String> {
    point
        .iter()
        .map(|(p, v)| format!("{}={v:?}", p.name()))
        .collect()
}

fn table<'a>(t: &'a mut toml::Table, key: &str, path: &str) -> Result<&'a mut toml::Table, String> {
    t.entry(key.to_string())
        .or_insert_with(|| toml::Value::Table(toml::Table::new()))
        .as_table_mut()
        .ok_or_else(|| format!("field `{path}` is not a table"))
}

fn scale_channel(ch: &mut toml::Table, k: f64, path: &str) -> Result<(), String> {
    if let Some(g) = ch.get_mut("gain") {
        let v = g
            .as_float()
            .or_else(|| g.as_integer().map(|i| i as f64))
            .ok_or_else(|| format!("field `{path}.gain` is not a number"))?;
        *g = toml::Value::Float(v * k);
        return Ok(());
    }
    if let Some(num) = ch.get_mut("num").and_then(toml::Value::as_array_mut) {
        for c in num.iter_mut() {
            let v = c
                .as_float()
                .or_else(|| c.as_integer().map(|i| i as f64))
                .ok_or_else(|| format!("field `{path}.num` has a non-number"))?;
            *c = toml::Value::Float(v * k);
        }
        return Ok(());
    }
    Err(format!("field `{path}`: no gain or num to scale"))
}

/// Write a grid point into the scenario's TOML table.
///
/// # Errors
/// A message naming the field when the table does not have the expected shape (a linear plant
/// for a sitl-only parameter, a channel with neither gain nor num).
pub fn apply(t: &mut toml::Table, point: &[(Param, f64)]) -> Result<(), String> {
    let is_sitl = t
        .get("plant")
        .and_then(|p| p.get("kind"))
        .and_then(toml::Value::as_str)
        == Some("sitl");
    for &(param, v) in point {
        if param.sitl_only() && !is_sitl {
            return Err(format!(
                "--param {param}: applies to plant.kind = \"sitl\" (this scenario's plant is not)"
            ));
        }
        match param {
            Param::Beta => {
                table(t, "controller", "controller")?.insert("beta".into(), toml::Value::Float(v));
            }
            Param::GainScale(which) => {
                let ctl = table(t, "controller", "controller")?;
                for (c, name) in CHANNELS
                    .iter()
                    .enumerate()
                    .filter(|(c, _)| which.is_none_or(|w| w == *c))
                {
                    let alias = format!("n{}", c + 1);
                    let key = if ctl.contains_key(*name) {
                        name.to_string()
                    } else {
                        alias
                    };
                    let path = format!("controller.{key}");
                    let ch = ctl
                        .get_mut(&key)
                        .and_then(toml::Value::as_table_mut)
                        .ok_or_else(|| format!("field `{path}` missing: no channel to scale"))?;
                    scale_channel(ch, v, &path)?;
                }
            }
            Param::LinkLoss | Param::LinkLatency | Param::LinkJitter => {
                let key = match param {
                    Param::LinkLoss => "link_loss_pct",
                    Param::LinkLatency => "link_latency_ms",
                    _ => "link_jitter_ms",
                };
                let plant = table(t, "plant", "plant")?;
                table(plant, "sitl", "plant.sitl")?.insert(key.into(), toml::Value::Float(v));
            }
            Param::Wind(axis) => {
                let plant = table(t, "plant", "plant")?;
                let sitl = table(plant, "sitl", "plant.sitl")?;
                let mut w = [0.0f64; 3];
                if let Some(old) = sitl.get("wind_ned_mps").and_then(toml::Value::as_array) {
                    for (k, c) in old.iter().take(3).enumerate() {
                        w[k] = c
                            .as_float()
                            .or_else(|| c.as_integer().map(|i| i as f64))
                            .unwrap_or(0.0);
                    }
                }
                w[axis] = v;
                sitl.insert(
                    "wind_ned_mps".into(),
                    toml::Value::Array(w.iter().map(|&x| toml::Value::Float(x)).collect()),
                );
            }
            Param::MassScale | Param::InertiaScale => {
                let key = if param == Param::MassScale {
                    "mass_scale"
                } else {
                    "inertia_scale"
                };
                let plant = table(t, "plant", "plant")?;
                table(plant, "sitl", "plant.sitl")?.insert(key.into(), toml::Value::Float(v));
            }
            Param::Profile => {
                let name = PROFILES
                    .get(v as usize)
                    .ok_or_else(|| format!("--param profile: code {v} is not a sensor profile"))?;
                let plant = table(t, "plant", "plant")?;
                table(plant, "sitl", "plant.sitl")?
                    .insert("profile".into(), toml::Value::String((*name).to_string()));
            }
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn lists_and_ranges() {
        assert_eq!(
            parse_axis("beta=0.5,1,2").unwrap().values,
            vec![0.5, 1.0, 2.0]
        );
        let r = parse_axis("beta=0.5:4:8").unwrap().values;
        assert_eq!(r.len(), 8);
        assert_eq!((r[0], r[7]), (0.5, 4.0));
        assert!((r[1] - 1.0).abs() < 1e-15);
        assert_eq!(
            parse_axis("gain_yaw=2").unwrap().param,
            Param::GainScale(Some(5))
        );
    }

    #[test]
    fn bad_input_is_named() {
        for (arg, needle) in [
            ("beta", "NAME=VALUES"),
            ("beta=1,x", "\"x\" is not a number"),
            ("beta=-1", "must be a finite number > 0"),
            ("beta=1:2", "LO:HI:N"),
            ("beta=2:1:3", "LO < HI"),
            ("beta=1:2:1", "2..=10000"),
            ("loss=150", "percentage"),
            ("mass=0.05", "0.1..10"),
            ("inertia=inf", "0.1..10"),
            ("profile=fast", "not a sensor profile"),
            ("profile=1.5", "a sensor profile: ideal, vision, gnss"),
            ("profile=3", "a sensor profile: ideal, vision, gnss"),
            ("foo=1", "unknown parameter"),
        ] {
            let e = parse_axis(arg).unwrap_err();
            assert!(e.contains(needle), "{arg}: {e}");
        }
    }

    #[test]
    fn product_is_row_major_and_refuses_duplicates() {
        let a = parse_axis("beta=1,2").unwrap();
        let b = parse_axis("latency=0,10,20").unwrap();
        let g = product(&[a.clone(), b]).unwrap();
        assert_eq!(g.len(), 6);
        assert_eq!(g[1], vec![(Param::Beta, 1.0), (Param::LinkLatency, 10.0)]);
        assert!(product(&[a.clone(), a]).unwrap_err().contains("twice"));
    }

    #[test]
    fn apply_writes_fields_and_scales_gains() {
        let mut t: toml::Table = toml::from_str(
            "[plant]\nkind = \"sitl\"\n[plant.sitl]\nwind_ned_mps = [1.0, 2.0, 0.0]\n[controller]\nbeta = 1.0\n[controller.x]\ngain = 2.0\n[controller.n2]\nnum = [1.0, 3]\n",
        )
        .unwrap();
        apply(
            &mut t,
            &[
                (Param::Beta, 2.5),
                (Param::GainScale(Some(0)), 3.0),
                (Param::GainScale(Some(1)), 2.0),
                (Param::Wind(2), -0.5),
            ],
        )
        .unwrap();
        assert_eq!(t["controller"]["beta"].as_float(), Some(2.5));
        assert_eq!(t["controller"]["x"]["gain"].as_float(), Some(6.0));
        assert_eq!(t["controller"]["n2"]["num"][1].as_float(), Some(6.0));
        assert_eq!(t["plant"]["sitl"]["wind_ned_mps"][1].as_float(), Some(2.0));
        assert_eq!(t["plant"]["sitl"]["wind_ned_mps"][2].as_float(), Some(-0.5));
        let mut lin: toml::Table = toml::from_str("[plant]\nkind = \"linear\"\n").unwrap();
        assert!(apply(&mut lin, &[(Param::LinkLatency, 5.0)])
            .unwrap_err()
            .contains("plant.kind = \"sitl\""));
        assert!(apply(&mut lin, &[(Param::MassScale, 1.2)])
            .unwrap_err()
            .contains("plant.kind = \"sitl\""));
    }

    #[test]
    fn mass_and_inertia_reach_the_validated_scenario() {
        let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("../scenarios/paper-case-study.toml");
        let base: toml::Table = toml::from_str(&std::fs::read_to_string(&path).unwrap()).unwrap();
        let spec = |point: &[(Param, f64)]| {
            let mut t = base.clone();
            apply(&mut t, point).unwrap();
            match crate::scenario::parse(&toml::to_string(&t).unwrap(), &path)
                .unwrap()
                .plant
                .kind
            {
                crate::scenario::PlantKind::Sitl(s) => (s.mass_scale, s.inertia_scale),
                other => panic!("{other:?}"),
            }
        };
        assert_eq!(spec(&[]), (1.0, 1.0));
        for p in product(&[
            parse_axis("mass=1,1.2").unwrap(),
            parse_axis("inertia=0.5,2").unwrap(),
        ])
        .unwrap()
        {
            assert_eq!(spec(&p), (p[0].1, p[1].1));
        }
        // sitl's range at its ends: inside is accepted, just outside (written into the table by
        // hand, past the --param check) is named by the scenario check with its value.
        assert_eq!(
            spec(&[(Param::MassScale, 0.1), (Param::InertiaScale, 10.0)]),
            (0.1, 10.0)
        );
        for (param, v, field) in [
            (Param::MassScale, 20.0, "plant.sitl.mass_scale"),
            (Param::MassScale, 0.0999, "plant.sitl.mass_scale"),
            (Param::InertiaScale, 10.001, "plant.sitl.inertia_scale"),
        ] {
            let mut t = base.clone();
            apply(&mut t, &[(param, v)]).unwrap();
            let e = crate::scenario::parse(&toml::to_string(&t).unwrap(), &path)
                .unwrap_err()
                .to_string();
            assert!(e.contains(field) && e.contains(&v.to_string()), "{e}");
        }
    }

    #[test]
    fn profile_names_reach_the_validated_scenario() {
        let ax = parse_axis("profile=ideal,vision,2").unwrap();
        assert_eq!(
            (ax.param, ax.values.clone()),
            (Param::Profile, vec![0.0, 1.0, 2.0])
        );
        let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("../scenarios/paper-case-study.toml");
        let base: toml::Table = toml::from_str(&std::fs::read_to_string(&path).unwrap()).unwrap();
        for (k, name) in PROFILES.iter().enumerate() {
            let point = vec![(Param::Profile, k as f64)];
            // What --emit-commands writes parses back to the same point.
            assert_eq!(
                parse_axis(&point_args(&point)[0]).unwrap().values,
                vec![k as f64]
            );
            let mut t = base.clone();
            apply(&mut t, &point).unwrap();
            match crate::scenario::parse(&toml::to_string(&t).unwrap(), &path)
                .unwrap()
                .plant
                .kind
            {
                crate::scenario::PlantKind::Sitl(s) => {
                    assert_eq!(s.profile.as_deref(), Some(*name))
                }
                other => panic!("{other:?}"),
            }
        }
    }

    #[test]
    fn point_args_round_trip() {
        let p = vec![(Param::Beta, 0.1 + 0.2)];
        let args = point_args(&p);
        let back = parse_axis(&args[0]).unwrap();
        assert_eq!(back.values[0], 0.1 + 0.2);
    }
}
