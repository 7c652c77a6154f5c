//! Concealed-effect scenarios: recordings made by a truth vehicle (see [`truth`]) with one or two
//! hidden effects, sensor noise that is not white (white plus first-order coloured) and
//! quantisation, and the thesis's concealment (the logged machine torques are the requests
//! before the pack's limits, the logged brake force is the driver's command before blending, the
//! grade is not logged, the HVAC load is missing from the logged auxiliary power), over several
//! drives, through a data logger (see [`logger`]: latencies, lags, slow channels, device clocks
//! that drift, lost frames and rows), with a manifest of what is hidden.
//!
//! Guarantee: the effects' parameters are drawn from the seed and the case (the same seed gives
//! the same files, and one case through several loggers has one truth); the truth plant shares no
//! code with the candidate terms of [`super::library`].

pub mod logger;
pub mod truth;

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use logger::{Logger, LoggerKind};
use truth::{Effects, TruthPlant, TruthState, Warmup};

use super::recording::Recording;
use crate::cycle::Cycle;
use crate::protocol::diagnosis::{Manifest, ManifestCase};
use crate::route::Route;
use crate::sim::driver::{DriverStyle, RouteDriver, TraceDriver};
use crate::sim::ems::{CdCsController, EmsInputs, EmsTables, Strategy};
use crate::units::G_MPS2;
use crate::vehicle::Vehicle;

/// Why scenarios could not be made.
#[derive(Debug, thiserror::Error)]
pub enum ScenarioError {
    #[error("{path}: {source}")]
    Io {
        path: String,
        source: std::io::Error,
    },
    #[error("route {path}: {message}")]
    Route { path: String, message: String },
    #[error("vehicle for case {case}: {message}")]
    Vehicle { case: String, message: String },
}

/// A small deterministic generator (SplitMix64) with normal deviates.
#[derive(Debug, Clone)]
pub struct Rng(u64);

impl Rng {
    pub fn new(seed: u64) -> Rng {
        Rng(seed ^ 0x9E37_79B9_7F4A_7C15)
    }
    pub fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }
    pub fn uniform(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 / (1u64 << 53) as f64
    }
    pub fn range(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * self.uniform()
    }
    pub fn normal(&mut self) -> f64 {
        let u1 = self.uniform().max(1e-300);
        let u2 = self.uniform();
        (-2.0 * u1.ln()).sqrt() * (2.0 * std::f64::consts::PI * u2).cos()
    }
}

/// Sensor noise of one logged signal: white σ, coloured σ (first order, ρ = 0.95 per second),
/// quantum.
#[derive(Debug, Clone, Copy)]
struct Sensor {
    white: f64,
    coloured: f64,
    quantum: f64,
}

const SENSORS: [(&str, Sensor); 14] = [
    (
        "v",
        Sensor {
            white: 0.02,
            coloured: 0.01,
            quantum: 0.01,
        },
    ),
    (
        "w_ice",
        Sensor {
            white: 0.5,
            coloured: 0.3,
            quantum: 0.1,
        },
    ),
    (
        "t_mga",
        Sensor {
            white: 0.3,
            coloured: 0.2,
            quantum: 0.1,
        },
    ),
    (
        "t_mgb",
        Sensor {
            white: 0.5,
            coloured: 0.3,
            quantum: 0.1,
        },
    ),
    (
        "brake",
        Sensor {
            white: 10.0,
            coloured: 5.0,
            quantum: 1.0,
        },
    ),
    (
        "aux",
        Sensor {
            white: 10.0,
            coloured: 10.0,
            quantum: 1.0,
        },
    ),
    (
        "soc",
        Sensor {
            white: 1e-4,
            coloured: 2e-4,
            quantum: 5e-4,
        },
    ),
    (
        "i",
        Sensor {
            white: 0.3,
            coloured: 0.3,
            quantum: 0.1,
        },
    ),
    (
        "v_batt",
        Sensor {
            white: 0.1,
            coloured: 0.1,
            quantum: 0.05,
        },
    ),
    (
        "fuel",
        Sensor {
            white: 0.01,
            coloured: 0.01,
            quantum: 0.001,
        },
    ),
    (
        "p_m",
        Sensor {
            white: 60.0,
            coloured: 40.0,
            quantum: 10.0,
        },
    ),
    (
        "w_m",
        Sensor {
            white: 0.5,
            coloured: 0.3,
            quantum: 0.1,
        },
    ),
    (
        "temp",
        Sensor {
            white: 0.1,
            coloured: 0.2,
            quantum: 0.1,
        },
    ),
    (
        "p_m2",
        Sensor {
            white: 60.0,
            coloured: 40.0,
            quantum: 10.0,
        },
    ),
];

fn sensor(name: &str) -> Sensor {
    SENSORS
        .iter()
        .find(|s| s.0 == name)
        .map_or(SENSORS[0].1, |s| s.1)
}

/// Adds noise to a clean signal and quantises it.
fn noisy(clean: &[f64], s: Sensor, level: f64, rng: &mut Rng, floor: Option<f64>) -> Vec<f64> {
    let rho: f64 = 0.95;
    let mut c = 0.0;
    clean
        .iter()
        .map(|&x| {
            c = rho * c + (1.0 - rho * rho).sqrt() * rng.normal();
            let y = x + level * (s.white * rng.normal() + s.coloured * c);
            let y = (y / s.quantum).round() * s.quantum;
            floor.map_or(y, |f| y.max(f))
        })
        .collect()
}

/// Noise on a signal that reads exactly zero when its source is off (wheel speed at rest, no
/// brake pressure, injectors off), never below zero.
fn gated(clean: &[f64], s: Sensor, level: f64, rng: &mut Rng) -> Vec<f64> {
    let n = noisy(clean, s, level, rng, Some(0.0));
    n.iter()
        .zip(clean)
        .map(|(&n, &c)| if c > 0.0 { n } else { 0.0 })
        .collect()
}

/// The shipped routes the scenarios drive, built in so that `phevlab scenarios` runs from any
/// folder.
const BUILT_IN_ROUTES: [(&str, &str); 3] = [
    (
        "route19.yaml",
        include_str!("../../../campaigns/routes/route19.yaml"),
    ),
    (
        "mixed-highway.yaml",
        include_str!("../../../campaigns/routes/mixed-highway.yaml"),
    ),
    (
        "short-urban.yaml",
        include_str!("../../../campaigns/routes/short-urban.yaml"),
    ),
];

/// A drive: a speed trace or a route with a driver style, and its initial SoC.
#[derive(Debug, Clone)]
pub enum Drive {
    Cycle(Cycle),
    Route(Route, DriverStyle),
}

impl Drive {
    fn name(&self) -> String {
        match self {
            Drive::Cycle(c) => c.name.clone(),
            Drive::Route(r, d) => format!("{}-{}", r.name.replace(' ', "-"), d.name()),
        }
    }
}

/// The drives available: the FTP-75 and modified MCT (from the built-in EPA schedules, or from
/// `cycles_dir` when given), and the routes of `routes_dir`.
#[derive(Debug, Clone)]
pub struct Drives {
    pub ftp: Option<Cycle>,
    pub mct: Option<Cycle>,
    pub route19: Route,
    pub highway: Route,
    pub urban: Route,
}

impl Drives {
    /// The drives, with the routes read from `routes_dir` or, without one, the shipped routes
    /// built into the binary (`campaigns/routes`).
    pub fn load(
        routes_dir: Option<&Path>,
        cycles_dir: Option<&Path>,
    ) -> Result<Drives, ScenarioError> {
        let route = |n: &str| match routes_dir {
            Some(dir) => {
                let p = dir.join(n);
                Route::from_file(&p).map_err(|e| ScenarioError::Route {
                    path: p.display().to_string(),
                    message: e.to_string(),
                })
            }
            None => {
                let text = BUILT_IN_ROUTES
                    .iter()
                    .find(|r| r.0 == n)
                    .map_or("", |r| r.1);
                Route::from_yaml_str(text, n).map_err(|e| ScenarioError::Route {
                    path: format!("built-in {n}"),
                    message: e.to_string(),
                })
            }
        };
        // Built into the binary unless a folder overrides them (`Cycle::resolve`).
        let (ftp, mct) = (
            Cycle::resolve("ftp75", cycles_dir).ok(),
            Cycle::resolve("mct", cycles_dir).ok(),
        );
        Ok(Drives {
            ftp,
            mct,
            route19: route("route19.yaml")?,
            highway: route("mixed-highway.yaml")?,
            urban: route("short-urban.yaml")?,
        })
    }
}

/// The suite's noise levels (multiples of each sensor's base noise).
pub const NOISE_LEVELS: [f64; 3] = [0.5, 1.0, 2.0];

/// Hidden effects that no library term has the form of: the right verdict is `unexplained`.
pub const OUT_OF_LIBRARY: [&str; 2] = ["coulombic_efficiency", "charge_resistance"];

/// A case to generate.
#[derive(Debug, Clone)]
pub struct CaseSpec {
    /// The case and its noise level, without the logger (the truth's parameters are drawn from
    /// it, so one case at several logger settings has one truth).
    pub name: String,
    pub hidden: Vec<&'static str>,
    pub noise_level: f64,
    /// The thesis's case: the model vehicle is the given one without its calibration (SoC_min
    /// 15 %, fuel gain 1), the truth has the published SoC_min and gain.
    pub thesis: bool,
    /// Both recordings about an hour long (route 19 and the mixed highway, alternated).
    pub long: bool,
    /// The recordings' sample step, s (the truth plant and its controller step at it, or finer
    /// where the logger oversamples).
    pub dt_s: f64,
    /// The logger between the truth and the recording.
    pub logger: LoggerKind,
}

impl CaseSpec {
    /// The case's name in the manifest and its files: the name and the logger.
    pub fn case_name(&self) -> String {
        format!("{}@{}", self.name, self.logger.name())
    }
    /// What the diagnosis should answer.
    pub fn expected_verdict(&self) -> &'static str {
        if self.hidden.is_empty() {
            "no_mismatch"
        } else if self.hidden.iter().any(|h| OUT_OF_LIBRARY.contains(h)) {
            "unexplained"
        } else {
            "explained"
        }
    }
}

/// The case used to time the diagnosis: a hidden HVAC load over two one-hour drives.
pub fn hour_case(noise_level: f64, logger: LoggerKind) -> CaseSpec {
    CaseSpec {
        name: format!("hour@noise{noise_level}"),
        hidden: vec!["hidden_aux_load"],
        noise_level,
        thesis: false,
        long: true,
        dt_s: 1.0,
        logger,
    }
}

/// The full suite: every library effect alone, four pairs, the thesis's case, the effects out of
/// the library and three null cases, each at `noise_level` through `logger`.
pub fn suite(noise_level: f64, logger: LoggerKind) -> Vec<CaseSpec> {
    let mut v = suite_cases(noise_level, logger);
    for c in &mut v {
        c.name = format!("{}@noise{noise_level}", c.name);
    }
    v
}

fn suite_cases(noise_level: f64, logger: LoggerKind) -> Vec<CaseSpec> {
    let case = |name: String, hidden: Vec<&'static str>, thesis: bool| CaseSpec {
        name,
        hidden,
        noise_level,
        thesis,
        long: false,
        dt_s: 1.0,
        logger,
    };
    let mut v = vec![case(
        "thesis".into(),
        vec!["battery_power_limit", "fuel_map_scale"],
        true,
    )];
    for c in super::library::CANDIDATES {
        v.push(case(c.id.into(), vec![c.id], false));
    }
    for pair in [
        ["battery_power_limit", "fuel_map_scale"],
        ["hidden_aux_load", "fuel_map_scale"],
        ["mass_error", "capacity_fade"],
        ["resistance_scale", "engine_warmup"],
    ] {
        v.push(case(pair.join("+"), pair.to_vec(), false));
    }
    for id in OUT_OF_LIBRARY {
        v.push(case(id.into(), vec![id], false));
    }
    for i in 1..=3 {
        v.push(case(format!("null{i}"), Vec::new(), false));
    }
    v
}

/// What the generator made of one case.
#[derive(Debug, Clone)]
pub struct CaseOut {
    pub manifest: ManifestCase,
    pub calibrate: Vec<Recording>,
    pub validate: Vec<Recording>,
    /// The model vehicle for this case, when it is not the given one.
    pub model_vehicle: Option<Vehicle>,
    /// Per recording, per hidden effect that acts on some samples only: how much the effect
    /// moves what it touches first, per sample, in that channel's unit (A of battery current
    /// for the discharge and charge limits, g/s of fuel for the fuel terms, m/s of one step's
    /// speed change for the force terms). Effects that act on every sample have none.
    pub magnitudes: BTreeMap<String, BTreeMap<String, Vec<f64>>>,
}

type ParamMap = BTreeMap<String, BTreeMap<String, f64>>;

fn put(m: &mut ParamMap, id: &str, name: &str, v: f64) {
    m.entry(id.to_owned())
        .or_default()
        .insert(name.to_owned(), v);
}

/// The thesis's uncalibrated model: the given vehicle with SoC_min 15 % and fuel gain 1.
pub fn uncalibrated(vehicle: &Vehicle) -> Result<Vehicle, String> {
    let mut f = vehicle.file.clone();
    f.engine.fuel_gain.value = 1.0;
    f.engine.fuel_gain.unit = "1".into();
    f.engine.fuel_gain.source = "uncalibrated (before Eq. 2.35)".into();
    f.battery.soc_min.value = 15.0;
    f.battery.soc_min.unit = "%".into();
    f.battery.soc_min.source = "uncalibrated (before Eqs. 2.25-2.33)".into();
    f.name = format!("{} (uncalibrated)", f.name);
    Vehicle::from_parsed(f, "uncalibrated model", Path::new(".")).map_err(|e| e.to_string())
}

/// Draws the truth effects of `spec` from `rng`, relative to the model vehicle.
fn draw(
    spec: &CaseSpec,
    model: &Vehicle,
    rng: &mut Rng,
) -> (Effects, ParamMap, ParamMap, BTreeMap<String, String>, f64) {
    let mut fx = Effects::default();
    let (mut truep, mut equiv) = (ParamMap::new(), ParamMap::new());
    let mut form = BTreeMap::new();
    let mut ems_target = model.controller.cs_soc_target;
    for &id in &spec.hidden {
        let sign = if rng.uniform() < 0.5 { -1.0 } else { 1.0 };
        match id {
            "battery_power_limit" => {
                let (s0, w) = if spec.thesis {
                    (0.2583, 0.02)
                } else {
                    (
                        model.battery.soc_min + rng.range(0.01, 0.03),
                        rng.range(0.02, 0.035),
                    )
                };
                fx.power_taper = Some((s0, w));
                ems_target = s0 + 0.003;
                put(&mut truep, id, "soc_zero_power", s0);
                put(&mut truep, id, "taper_width", w);
                put(&mut equiv, id, "soc_min", s0);
                form.insert(id.into(), "discharge power tapers smoothly (smoothstep) from the pack's current-limited peak to zero over the taper width above soc_zero_power".into());
            }
            "fuel_map_scale" => {
                let g = if spec.thesis {
                    1.155
                } else {
                    1.0 + sign * rng.range(0.07, 0.18)
                };
                fx.fuel_gain = Some((g, 0.03));
                put(&mut truep, id, "gain", g);
                put(&mut truep, id, "load_slope", 0.03);
                form.insert(id.into(), "fuel × gain × (1 + 0.03·(T/T_max − ½))".into());
            }
            "hidden_aux_load" => {
                let m = rng.range(800.0, 2500.0);
                let per = rng.range(200.0, 400.0);
                fx.hvac = Some((m, 0.3, per));
                put(&mut truep, id, "mean_w", m);
                put(&mut truep, id, "period_s", per);
                form.insert(
                    id.into(),
                    "HVAC compressor cycling ±30 % about its mean, missing from the logged P_AUX"
                        .into(),
                );
            }
            "capacity_fade" => {
                let f = rng.range(0.75, 0.9);
                fx.capacity = Some(f);
                put(&mut truep, id, "capacity_factor", f);
                put(&mut equiv, id, "capacity_factor", f);
                form.insert(id.into(), "capacity × factor".into());
            }
            "resistance_scale" => {
                let f = rng.range(1.5, 2.2);
                fx.resistance = Some((f, 0.02));
                put(&mut truep, id, "factor", f);
                put(&mut truep, id, "rise_per_100a", 0.02);
                form.insert(id.into(), "R0 × factor × (1 + 0.02·|I|/100 A)".into());
            }
            "resistance_temperature" => {
                let ea = rng.range(2500.0, 4000.0);
                let t0 = rng.range(-5.0, 8.0);
                let tau = rng.range(800.0, 1500.0);
                fx.arrhenius = Some((ea, t0, 25.0, tau));
                put(&mut truep, id, "activation_k", ea);
                put(&mut truep, id, "start_c", t0);
                form.insert(
                    id.into(),
                    "R0 × exp(E/R·(1/T − 1/298 K)), pack warming from start_c to 25 °C".into(),
                );
            }
            "ocv_offset" => {
                let o = sign * rng.range(3.0, 8.0);
                fx.ocv = Some((o, 0.1));
                put(&mut truep, id, "offset_v", o);
                put(&mut truep, id, "slope", 0.1);
                form.insert(id.into(), "V_oc + offset·(1 + 0.1·(SoC − ½))".into());
            }
            "regen_limit" => {
                let cap = rng.range(15_000.0, 30_000.0);
                fx.regen_cap_w = Some(cap);
                put(&mut truep, id, "soft_cap_w", cap);
                form.insert(
                    id.into(),
                    "charge power saturates softly: −cap·tanh(−P/cap)".into(),
                );
            }
            "road_grade" => {
                let hills: Vec<(f64, f64, f64)> = (0..4)
                    .map(|i| {
                        let l = [900.0, 1700.0, 2900.0, 4700.0][i] * rng.range(0.8, 1.25);
                        let a = l * rng.range(0.002, 0.0045);
                        (a, l, rng.range(0.0, std::f64::consts::TAU))
                    })
                    .collect();
                for (i, h) in hills.iter().enumerate() {
                    put(&mut truep, id, &format!("hill{i}_amplitude_m"), h.0);
                    put(&mut truep, id, &format!("hill{i}_wavelength_m"), h.1);
                }
                fx.hills = Some(hills);
                form.insert(
                    id.into(),
                    "elevation Σ aᵢ·sin(2πs/λᵢ + φᵢ), grade = atan(dh/ds), not logged".into(),
                );
            }
            "mass_error" => {
                let dm = rng.range(250.0, 600.0);
                fx.mass_delta_kg = Some(dm);
                put(&mut truep, id, "mass_delta_kg", dm);
                put(&mut equiv, id, "mass_delta", dm);
                form.insert(id.into(), "extra mass (passengers, cargo)".into());
            }
            "road_load_error" => {
                let kr = 1.0 + sign * rng.range(0.15, 0.3);
                let ka = 1.0 + rng.range(0.15, 0.35);
                fx.road_load = Some((kr, ka, 1.0));
                put(&mut truep, id, "rolling_factor", kr);
                put(&mut truep, id, "aero_factor", ka);
                put(&mut truep, id, "gust_sigma_mps", 1.0);
                form.insert(
                    id.into(),
                    "rolling × factor, aero × factor on (v + gusting wind)²".into(),
                );
            }
            "motor_loss_scale" => {
                let f = rng.range(1.4, 2.0);
                fx.motor_loss = Some((f, 0.0));
                put(&mut truep, id, "loss_factor", f);
                put(&mut equiv, id, "loss_factor", f);
                form.insert(id.into(), "machine losses × factor".into());
            }
            "engine_warmup" => {
                let w = Warmup {
                    extra: rng.range(0.25, 0.5),
                    ambient_c: rng.range(0.0, 20.0),
                    warm_c: 90.0,
                    capacity_j_per_k: rng.range(60e3, 120e3),
                    heat_share: 0.3,
                    loss_w_per_k: rng.range(15.0, 40.0),
                };
                fx.warmup = Some(w);
                put(&mut truep, id, "extra_fraction", w.extra);
                put(&mut truep, id, "ambient_c", w.ambient_c);
                put(
                    &mut truep,
                    id,
                    "capacity_kj_per_k",
                    w.capacity_j_per_k / 1e3,
                );
                put(&mut truep, id, "loss_w_per_k", w.loss_w_per_k);
                form.insert(id.into(), "fuel × (1 + a·((90 °C − T)/(90 °C − T_amb))²), T a lumped coolant warmed by 30 % of the fuel's heat and cooled by the air, also while the engine is off".into());
            }
            "current_sensor_bias" => {
                let b = sign * rng.range(1.0, 3.0);
                let d = rng.range(-0.3, 0.3);
                fx.current_bias = Some((b, d));
                put(&mut truep, id, "bias_a", b);
                put(&mut truep, id, "drift_a_per_h", d);
                form.insert(id.into(), "logged current = true + bias + drift·t".into());
            }
            "coulombic_efficiency" => {
                let eta = rng.range(0.94, 0.98);
                fx.coulombic_efficiency = Some(eta);
                put(&mut truep, id, "charge_efficiency", eta);
                form.insert(id.into(), "only while charging the SoC gains η·|I|·Δt/C (discharge is counted in full): out of the library, whose capacity and current terms act both ways".into());
            }
            "charge_resistance" => {
                let k = rng.range(1.6, 2.4);
                fx.charge_resistance = Some(k);
                put(&mut truep, id, "charge_factor", k);
                form.insert(id.into(), "R0 × factor only while charging (charge-transfer overpotential): out of the library, whose resistance terms act both ways".into());
            }
            _ => {}
        }
    }
    (fx, truep, equiv, form, ems_target)
}

/// One truth drive: the recording, where each hidden effect acts, and the least-squares sums
/// of the hidden fuel scale (Σ m²·k, Σ m² over the map's fuel rate m and the scale k).
struct DriveOut {
    rec: Recording,
    active: BTreeMap<&'static str, Vec<bool>>,
    magnitude: BTreeMap<&'static str, Vec<f64>>,
    fuel_scale_sums: (f64, f64),
    /// Normal equations of the road-load factors that best stand for the truth's road load
    /// (gusts included) while moving: [Σx₁², Σx₁x₂, Σx₂², Σx₁y, Σx₂y] with x₁ = A + B·v,
    /// x₂ = C·v² and y the truth's road-load force.
    road_load_sums: [f64; 5],
}

/// What every drive of one case shares: the truth vehicle (`model`) and the one its controller
/// was calibrated for, the hidden effects and their names, the sensors' noise level, whether the
/// machines' channels are logged, and the recordings' sample step.
#[derive(Debug, Clone, Copy)]
struct DriveSettings<'a> {
    model: &'a Vehicle,
    controller: &'a Vehicle,
    fx: &'a Effects,
    hidden: &'a [&'static str],
    level: f64,
    log_machines: bool,
    dt_s: f64,
}

/// Closed-loop truth run of one drive: the CD-CS controller on the truth plant, logged with
/// noise and concealment.
fn run_drive(
    settings: &DriveSettings<'_>,
    drive: &Drive,
    soc0: f64,
    rng: &mut Rng,
    logger: &mut Logger,
) -> DriveOut {
    let DriveSettings {
        model,
        controller,
        fx,
        hidden,
        level,
        log_machines,
        dt_s: drive_dt_s,
    } = *settings;
    let plant = TruthPlant::new(model, fx.clone());
    let tables = EmsTables::new(controller);
    let mut ems = CdCsController::new(controller, &tables, Strategy::CdCs, soc0);
    let m_eq = model.equivalent_mass_kg();
    let r_w = model.body.wheel_radius_m;
    // The truth steps finer than the log where the logger needs sub-tick times.
    let os = logger.kind.oversample();
    let dt = drive_dt_s / os as f64;
    let mut x = TruthState {
        t_s: 0.0,
        soc: soc0,
        v_mps: 0.0,
        s_m: 0.0,
        v_batt_v: model.battery.voc_v(soc0),
        engine_on_s: 0.0,
        wind_mps: 0.0,
        coolant_c: fx.warmup.map_or(90.0, |w| w.ambient_c),
    };
    let mut cols: BTreeMap<&str, Vec<f64>> = BTreeMap::new();
    let mut active: BTreeMap<&'static str, Vec<bool>> = BTreeMap::new();
    let mut fuel_scale_sums = (0.0, 0.0);
    let mut magnitude: BTreeMap<&'static str, Vec<f64>> = BTreeMap::new();
    let mut road_load_sums = [0.0; 5];
    let push = |cols: &mut BTreeMap<&'static str, Vec<f64>>, k: &'static str, v: f64| {
        cols.entry(k).or_default().push(v)
    };
    let aux_w = model.aux_power_w;
    let (n_max, mut trace, mut route) = match drive {
        Drive::Cycle(c) => (
            (c.duration_s() / dt).ceil() as usize,
            Some((TraceDriver::new(m_eq, r_w), c)),
            None,
        ),
        Drive::Route(r, style) => {
            // Steps enough for the slowest driver (2 m/s on average) plus 20 min of stops.
            let limit_s = r.length_m / 2.0 + 1200.0;
            (
                (limit_s / dt).ceil() as usize,
                None,
                Some(RouteDriver::new(r, *style, m_eq, r_w)),
            )
        }
    };
    let mut cursor = 0usize;
    for k in 0..n_max {
        let t = k as f64 * dt;
        let rl = model.body.road_load_n(x.v_mps, 0.0, m_eq);
        let wheel = if let Some((drv, c)) = trace.as_mut() {
            let at = |tq: f64, cursor: &mut usize| {
                let n = c.time_s.len();
                if tq >= c.time_s[n - 1] {
                    return c.speed_mps[n - 1];
                }
                while *cursor + 1 < n && c.time_s[*cursor + 1] <= tq {
                    *cursor += 1;
                }
                let (t0, t1) = (c.time_s[*cursor], c.time_s[*cursor + 1]);
                let w = ((tq - t0) / (t1 - t0)).clamp(0.0, 1.0);
                c.speed_mps[*cursor] + w * (c.speed_mps[*cursor + 1] - c.speed_mps[*cursor])
            };
            let now = at(t, &mut cursor);
            let mut c2 = cursor;
            let next = at(t + dt, &mut c2);
            drv.wheel_torque_nm(now, next, x.v_mps, rl, dt)
        } else if let Some(drv) = route.as_mut() {
            let (a, _) = drv.reference(x.s_m, x.v_mps, dt);
            if drv.finished {
                break;
            }
            drv.wheel_torque_nm(a, x.v_mps, rl)
        } else {
            0.0
        };
        let u = ems.command(
            &EmsInputs {
                time_s: t,
                speed_mps: x.v_mps,
                soc: x.soc,
                v_batt_prev_v: x.v_batt_v,
                wheel_torque_nm: wheel,
                aux_w,
                grade_rad: 0.0,
            },
            dt,
        );
        let (soc, v) = (x.soc, x.v_mps);
        let (s_before, wind) = (x.s_m, x.wind_mps);
        // The file's rolling (A + B·v) and aerodynamic (C·v²) road load at this step's speed.
        let b = &model.body;
        let (x1, x2) = (
            b.road_load_a_n + b.road_load_b_nspm * v,
            b.road_load_c_ns2pm2 * v * v,
        );
        if let (Some((kr, ka, _)), true) = (fx.road_load, v > 0.0) {
            let va = v + wind;
            let y = kr * x1 + ka * b.road_load_c_ns2pm2 * va * va.abs();
            for (acc, add) in
                road_load_sums
                    .iter_mut()
                    .zip([x1 * x1, x1 * x2, x2 * x2, x1 * y, x2 * y])
            {
                *acc += add;
            }
        }
        let sig = plant.step(
            &mut x,
            u.engine_radps,
            u.mga_torque_nm,
            u.mgb_torque_nm,
            u.brake_n,
            aux_w,
            dt,
            rng.normal(),
        );
        push(&mut cols, "t", t);
        push(&mut cols, "v", v);
        push(
            &mut cols,
            "w_ice",
            if u.engine_radps > 0.1 {
                u.engine_radps
            } else {
                0.0
            },
        );
        push(&mut cols, "t_mga", u.mga_torque_nm);
        push(&mut cols, "t_mgb", u.mgb_torque_nm);
        push(&mut cols, "brake", u.brake_n);
        push(&mut cols, "aux", aux_w);
        push(&mut cols, "soc", soc);
        let bias = fx.current_bias.map_or(0.0, |(b, d)| b + d * t / 3600.0);
        push(&mut cols, "i", sig.current_a + bias);
        push(&mut cols, "v_batt", sig.voltage_v);
        push(&mut cols, "fuel", sig.fuel_gps);
        let m2 = sig.fuel_map_gps * sig.fuel_map_gps;
        fuel_scale_sums.0 += m2 * sig.fuel_scale;
        fuel_scale_sums.1 += m2;
        push(&mut cols, "p_mga", sig.mga_power_w);
        push(&mut cols, "p_mgb", sig.mgb_power_w);
        push(&mut cols, "w_mga", sig.mga_radps);
        push(&mut cols, "w_mgb", sig.mgb_radps);
        push(&mut cols, "temp", sig.temp_c);
        // Where each hidden effect acts: it moves what it touches first by more than half that
        // sensor's white noise (effects that act on every sample are flagged throughout).
        let v_b = sig.voltage_v.max(1.0);
        let half_i = 0.5 * sensor("i").white * level;
        let half_f = 0.5 * sensor("fuel").white * level;
        let half_v = 0.5 * sensor("v").white * level;
        let moving = if v > 0.0 || x.v_mps > 0.0 { 1.0 } else { 0.0 };
        for &id in hidden {
            let size = match id {
                "battery_power_limit" => Some((sig.taper_cut_w / v_b, half_i)),
                "regen_limit" => Some((sig.regen_cut_w / v_b, half_i)),
                "fuel_map_scale" => Some((
                    sig.fuel_gps * (1.0 - 1.0 / sig.fuel_scale.max(1e-9)).abs(),
                    half_f,
                )),
                // Extra mass only acts through inertia: the step's speed change would have
                // been Δm/m larger with the file's mass.
                "mass_error" => fx
                    .mass_delta_kg
                    .map(|dm| ((x.v_mps - v).abs() * dm / m_eq, half_v)),
                // Force terms: one step's speed change from the force the model lacks, while
                // the vehicle moves (at rest the brake holds it).
                "road_grade" => {
                    let g = fx.grade_rad(s_before);
                    Some((moving * G_MPS2 * g.sin().abs() * dt, half_v))
                }
                // The factors' part only: the gusts are wind noise on top, which no road-load
                // term (nor any other) predicts.
                "road_load_error" => fx.road_load.map(|(kr, ka, _)| {
                    let df = (kr - 1.0) * x1 + (ka - 1.0) * x2;
                    (moving * df.abs() * dt / m_eq, half_v)
                }),
                "engine_warmup" => fx.warmup.map(|_| {
                    let m = sig.warmup_extra;
                    (sig.fuel_gps * m / (1.0 + m), half_f)
                }),
                _ => None,
            };
            let act = match id {
                // The out-of-library effects act while charging only.
                "coulombic_efficiency" | "charge_resistance" => sig.current_a < 0.0,
                _ => size.is_none_or(|(m, half)| m > half),
            };
            active.entry(id).or_default().push(act);
            if let Some((m, _)) = size {
                magnitude.entry(id).or_default().push(m);
            }
        }
    }
    // The log: one row per tick, each channel through the logger, then the sensors' noise and
    // quantum (the logger's coarser where it has one), then lost frames and rows.
    let n_fine = cols.get("t").map_or(0, Vec::len);
    let ticks = n_fine.div_ceil(os);
    let every = |v: Vec<bool>| v.into_iter().step_by(os).collect::<Vec<bool>>();
    let active = active.into_iter().map(|(k, v)| (k, every(v))).collect();
    let magnitude = magnitude
        .into_iter()
        .map(|(k, v)| (k, v.into_iter().step_by(os).collect()))
        .collect();
    let c = |k: &str| cols.get(k).cloned().unwrap_or_default();
    let mut log = |name: &str, key: &str| logger.sample(name, &c(key), drive_dt_s, ticks);
    let logged: BTreeMap<&str, Vec<f64>> = [
        ("v", "v"),
        ("w_ice", "w_ice"),
        ("t_mga", "t_mga"),
        ("t_mgb", "t_mgb"),
        ("brake", "brake"),
        ("aux", "aux"),
        ("soc", "soc"),
        ("i", "i"),
        ("v_batt", "v_batt"),
        ("fuel", "fuel"),
        ("temp", "temp"),
        ("p_m", "p_mga"),
        ("p_m2", "p_mgb"),
        ("w_mga", "w_mga"),
        ("w_mgb", "w_mgb"),
    ]
    .into_iter()
    .map(|(name, key)| {
        let sensor_name = if key.starts_with("w_m") { "w_m" } else { name };
        (key, log(sensor_name, key))
    })
    .collect();
    // Injectors off, wheels at rest, no brake pressure: such a channel reads zero at the instant
    // its frame was taken (the lag of the fuel estimate does not outlast the injectors).
    let fuel_on: Vec<bool> = logger
        .sample_unlagged("fuel", &c("fuel"), drive_dt_s, ticks)
        .iter()
        .map(|f| *f > 0.0)
        .collect();
    let l = |k: &str| logged.get(k).cloned().unwrap_or_default();
    let scaled = |name: &str| {
        let mut s = sensor(name);
        s.quantum *= logger.quantum_scale(name);
        s
    };
    // The noise is drawn in the order the generator drew it before it had a logger, so that an
    // ideal log is the recording it made then.
    let mut rec = Recording {
        name: drive.name(),
        dt_s: drive_dt_s,
        time_s: (0..ticks).map(|k| k as f64 * drive_dt_s).collect(),
        speed_mps: gated(&l("v"), scaled("v"), level, rng),
        engine_radps: {
            let clean = l("w_ice");
            let n = noisy(&clean, scaled("w_ice"), level, rng, Some(0.0));
            n.iter()
                .zip(&clean)
                .map(|(&n, &c)| if c > 0.0 { n } else { 0.0 })
                .collect()
        },
        mga_torque_nm: noisy(&l("t_mga"), scaled("t_mga"), level, rng, None),
        mgb_torque_nm: noisy(&l("t_mgb"), scaled("t_mgb"), level, rng, None),
        brake_n: gated(&l("brake"), scaled("brake"), level, rng),
        aux_w: noisy(&l("aux"), scaled("aux"), level, rng, Some(0.0)),
        soc: noisy(&l("soc"), scaled("soc"), level, rng, None),
        current_a: noisy(&l("i"), scaled("i"), level, rng, None),
        voltage_v: noisy(&l("v_batt"), scaled("v_batt"), level, rng, None),
        fuel_gps: gated(&l("fuel"), scaled("fuel"), level, rng),
        grade_rad: None,
        mga_power_w: log_machines.then(|| noisy(&l("p_mga"), scaled("p_m"), level, rng, None)),
        mgb_power_w: log_machines.then(|| noisy(&l("p_mgb"), scaled("p_m2"), level, rng, None)),
        mga_radps: log_machines.then(|| noisy(&l("w_mga"), scaled("w_m"), level, rng, None)),
        mgb_radps: log_machines.then(|| noisy(&l("w_mgb"), scaled("w_m"), level, rng, None)),
        engine_torque_nm: None,
        output_torque_nm: None,
        temp_c: Some(noisy(&l("temp"), scaled("temp"), level, rng, None)),
        ignored_columns: Vec::new(),
    };
    for (f, on) in rec.fuel_gps.iter_mut().zip(&fuel_on) {
        if !on {
            *f = 0.0;
        }
    }
    for x in [
        &mut rec.speed_mps,
        &mut rec.engine_radps,
        &mut rec.mga_torque_nm,
        &mut rec.mgb_torque_nm,
        &mut rec.brake_n,
        &mut rec.aux_w,
        &mut rec.soc,
        &mut rec.current_a,
        &mut rec.voltage_v,
        &mut rec.fuel_gps,
    ] {
        logger.stale(x);
    }
    for x in [
        &mut rec.mga_power_w,
        &mut rec.mgb_power_w,
        &mut rec.mga_radps,
        &mut rec.mgb_radps,
        &mut rec.temp_c,
    ]
    .into_iter()
    .flatten()
    {
        logger.stale(x);
    }
    let rec = logger.drop_rows(rec);
    DriveOut {
        rec,
        active,
        magnitude,
        fuel_scale_sums,
        road_load_sums,
    }
}

pub use super::compare::windows_of;

/// Generates one case.
pub fn generate_case(
    given: &Vehicle,
    drives: &Drives,
    spec: &CaseSpec,
    seed: u64,
) -> Result<CaseOut, ScenarioError> {
    let mut h: u64 = seed;
    for b in spec.name.bytes() {
        h = h.wrapping_mul(1_000_003).wrapping_add(u64::from(b));
    }
    let mut rng = Rng::new(h ^ (spec.noise_level.to_bits()));
    // The logger draws from its own stream: the truth's draws are the same through every logger.
    let mut logger_rng = Rng::new(h ^ 0x5EED_0F10_66E5 ^ (spec.logger as u64));
    let mut logger = Logger::new(spec.logger, &mut logger_rng);
    let model = if spec.thesis {
        uncalibrated(given).map_err(|message| ScenarioError::Vehicle {
            case: spec.name.clone(),
            message,
        })?
    } else {
        given.clone()
    };
    let (fx, truep, mut equiv, form, ems_target) = draw(spec, &model, &mut rng);
    let mut controller = model.clone();
    controller.controller.cs_soc_target = ems_target;
    let cs0 = ems_target + 0.006;
    // Drives: calibration and validation differ, except for a grade map (distance-indexed, it
    // only transfers along the same road).
    let styles = [
        DriverStyle::Normal,
        DriverStyle::Aggressive,
        DriverStyle::Relaxed,
    ];
    let pick = rng.next_u64() as usize;
    let (cal, val, soc_cal, soc_val): (Drive, Drive, f64, f64) = if spec.long {
        let (a, b) = (drives.route19.clone(), drives.highway.clone());
        let hour = |name: &str| {
            Route::concat(
                name,
                &[a.clone(), b.clone(), a.clone(), b.clone(), a.clone()],
            )
        };
        (
            Drive::Route(hour("hour A"), styles[pick % 3]),
            Drive::Route(hour("hour B"), styles[(pick + 1) % 3]),
            cs0,
            cs0,
        )
    } else if fx.hills.is_some() {
        let r = if pick.is_multiple_of(2) {
            drives.route19.clone()
        } else {
            drives.highway.clone()
        };
        (
            Drive::Route(r.clone(), styles[pick % 3]),
            Drive::Route(r, styles[(pick + 1) % 3]),
            cs0,
            cs0,
        )
    } else if spec.thesis {
        let cal = drives.mct.clone().map_or_else(
            || {
                Drive::Route(
                    Route::concat(
                        "route19 twice",
                        &[drives.route19.clone(), drives.route19.clone()],
                    ),
                    DriverStyle::Normal,
                )
            },
            Drive::Cycle,
        );
        (
            cal,
            Drive::Route(drives.highway.clone(), DriverStyle::Normal),
            0.32,
            cs0,
        )
    } else {
        let mut pool: Vec<Drive> = vec![
            Drive::Route(drives.route19.clone(), styles[pick % 3]),
            Drive::Route(drives.highway.clone(), styles[(pick / 3) % 3]),
        ];
        if let Some(c) = &drives.ftp {
            pool.push(Drive::Cycle(c.clone()));
        }
        if let Some(c) = &drives.mct {
            pool.push(Drive::Cycle(c.clone()));
        }
        let a = pick % pool.len();
        let b = (a + 1 + (pick / 7) % (pool.len() - 1)) % pool.len();
        // Warm-up only shows from a cold start, a discharge limit only near the floor.
        let needs_engine = spec.hidden.iter().any(|h| {
            [
                "fuel_map_scale",
                "engine_warmup",
                "battery_power_limit",
                "regen_limit",
                // Charging-only effects need charging: the engine charges in charge sustaining.
                "coulombic_efficiency",
                "charge_resistance",
            ]
            .contains(h)
        });
        let cd = !needs_engine
            && spec.hidden.iter().any(|h| {
                [
                    "capacity_fade",
                    "current_sensor_bias",
                    "ocv_offset",
                    "resistance_scale",
                    "resistance_temperature",
                    "hidden_aux_load",
                    "motor_loss_scale",
                ]
                .contains(h)
            });
        // A cold engine is started after minutes of electric driving, as a plug-in hybrid's is:
        // warm-up must follow the engine's own heat, not the recording's clock.
        let cold_ev_start = spec.hidden.contains(&"engine_warmup");
        let start = |rng: &mut Rng| {
            if cd {
                rng.range(0.45, 0.8)
            } else if cold_ev_start {
                cs0 + rng.range(0.02, 0.04)
            } else {
                cs0
            }
        };
        let s0 = start(&mut rng);
        let s1 = start(&mut rng);
        (pool[a].clone(), pool[b].clone(), s0, s1)
    };
    let settings = DriveSettings {
        model: &model,
        controller: &controller,
        fx: &fx,
        hidden: &spec.hidden,
        level: spec.noise_level,
        log_machines: spec.thesis || rng.uniform() < 0.5,
        dt_s: spec.dt_s,
    };
    let DriveOut {
        rec: mut c_rec,
        active: c_act,
        magnitude: c_mag,
        fuel_scale_sums,
        road_load_sums,
    } = run_drive(&settings, &cal, soc_cal, &mut rng, &mut logger);
    let DriveOut {
        rec: mut v_rec,
        active: v_act,
        magnitude: v_mag,
        ..
    } = run_drive(&settings, &val, soc_val, &mut rng, &mut logger);
    let stem = spec.case_name().replace(['+', '@'], "-");
    c_rec.name = format!("{stem}-cal-{}.csv", c_rec.name);
    v_rec.name = format!("{stem}-val-{}.csv", v_rec.name);
    let mut magnitudes = BTreeMap::new();
    for (rec, mag) in [(&c_rec, c_mag), (&v_rec, v_mag)] {
        if !mag.is_empty() {
            magnitudes.insert(
                rec.name.clone(),
                mag.into_iter().map(|(k, v)| (k.to_owned(), v)).collect(),
            );
        }
    }
    let truth_magnitude_files = magnitudes
        .keys()
        .map(|r: &String| (r.clone(), truth_file_name(r)))
        .collect();
    let mut truth_windows: BTreeMap<String, BTreeMap<String, Vec<[f64; 2]>>> = BTreeMap::new();
    for (rec, act) in [(&c_rec, &c_act), (&v_rec, &v_act)] {
        for (id, flag) in act {
            truth_windows
                .entry((*id).to_owned())
                .or_default()
                .insert(rec.name.clone(), windows_of(&rec.time_s, flag));
        }
    }
    // Library equivalents that depend on the run.
    if let Some((f, c)) = fx.resistance {
        let mean_i = c_rec.current_a.iter().map(|i| i.abs()).sum::<f64>() / c_rec.len() as f64;
        put(
            &mut equiv,
            "resistance_scale",
            "resistance_factor",
            f * (1.0 + c * mean_i / 100.0),
        );
    }
    if fx.fuel_gain.is_some() && fuel_scale_sums.1 > 0.0 {
        // The constant gain that best stands for the load-dependent one on the fitted drive.
        put(
            &mut equiv,
            "fuel_map_scale",
            "fuel_gain",
            fuel_scale_sums.0 / fuel_scale_sums.1,
        );
    }
    let [s11, s12, s22, s1y, s2y] = road_load_sums;
    let det = s11 * s22 - s12 * s12;
    if fx.road_load.is_some() && det.abs() > 1e-12 * s11 * s22 {
        // The factors that best stand for the truth's road load, gusts included, on the fitted
        // drive (a gust realisation moves them a few per cent off the truth's own factors).
        put(
            &mut equiv,
            "road_load_error",
            "rolling_factor",
            (s22 * s1y - s12 * s2y) / det,
        );
        put(
            &mut equiv,
            "road_load_error",
            "aero_factor",
            (s11 * s2y - s12 * s1y) / det,
        );
    }
    if fx.hvac.is_some() {
        // A constant load stands for the cycling one by its mean over the fitted drive.
        let mean = c_rec.time_s.iter().map(|t| fx.hvac_w(*t)).sum::<f64>() / c_rec.len() as f64;
        put(&mut equiv, "hidden_aux_load", "power", mean);
    }
    if let Some((o, s)) = fx.ocv {
        let mean_soc = c_rec.soc.iter().sum::<f64>() / c_rec.len() as f64;
        put(
            &mut equiv,
            "ocv_offset",
            "offset",
            o * (1.0 + s * (mean_soc - 0.5)),
        );
    }
    if let Some((b, d)) = fx.current_bias {
        let t_end = c_rec.time_s.last().copied().unwrap_or(0.0);
        put(
            &mut equiv,
            "current_sensor_bias",
            "bias",
            b + d * t_end / 2.0 / 3600.0,
        );
    }
    if let Some((ea, ..)) = fx.arrhenius {
        // The least-squares β of 1 + β(25 − T) against the Arrhenius factor over the recorded temperatures.
        let (mut num, mut den) = (0.0, 0.0);
        for k in 0..c_rec.len() {
            let t = fx.temperature_c(c_rec.time_s[k]);
            let x = 25.0 - t;
            let y = (ea * (1.0 / (t + 273.15) - 1.0 / 298.15)).exp() - 1.0;
            num += x * y;
            den += x * x;
        }
        if den > 0.0 {
            put(&mut equiv, "resistance_temperature", "beta", num / den);
        }
    }
    let manifest = ManifestCase {
        case: spec.case_name(),
        hidden: spec.hidden.iter().map(|s| (*s).to_owned()).collect(),
        calibrate: vec![c_rec.name.clone()],
        validate: vec![v_rec.name.clone()],
        vehicle: spec
            .thesis
            .then(|| "thesis-model-vehicle/vehicle.yaml".to_owned()),
        noise_level: spec.noise_level,
        true_parameters: truep,
        library_equivalent: equiv,
        truth_form: form,
        truth_windows,
        truth_magnitude_files,
        logger: spec.logger.name().to_owned(),
        expected_verdict: spec.expected_verdict().to_owned(),
        logger_truth: logger.truth(),
    };
    Ok(CaseOut {
        manifest,
        calibrate: vec![c_rec],
        validate: vec![v_rec],
        model_vehicle: spec.thesis.then_some(model),
        magnitudes,
    })
}

/// The file beside recording `name` holding its hidden effects' per-sample magnitudes.
fn truth_file_name(name: &str) -> String {
    format!("{}.truth.csv", name.trim_end_matches(".csv"))
}

/// The magnitudes of one recording as CSV: `t_s` and one column per effect.
fn magnitudes_csv(rec: &Recording, m: &BTreeMap<String, Vec<f64>>) -> String {
    use std::fmt::Write as _;
    let mut s = String::from("t_s");
    for k in m.keys() {
        let _ = write!(s, ",{k}");
    }
    s.push('\n');
    for (i, t) in rec.time_s.iter().enumerate() {
        let _ = write!(s, "{t}");
        for v in m.values() {
            let _ = write!(s, ",{}", v.get(i).copied().unwrap_or(0.0));
        }
        s.push('\n');
    }
    s
}

/// Writes the cases' recordings, the thesis model vehicle (exported) and `manifest.json`.
pub fn write(
    dir: &Path,
    given: &Vehicle,
    seed: u64,
    cases: &[CaseOut],
) -> Result<PathBuf, ScenarioError> {
    let io = |p: &Path| {
        let path = p.display().to_string();
        move |source| ScenarioError::Io { path, source }
    };
    std::fs::create_dir_all(dir).map_err(io(dir))?;
    for c in cases {
        for r in c.calibrate.iter().chain(&c.validate) {
            let p = dir.join(&r.name);
            std::fs::write(&p, r.to_csv()).map_err(io(&p))?;
            if let Some(m) = c.magnitudes.get(&r.name) {
                let p = dir.join(truth_file_name(&r.name));
                std::fs::write(&p, magnitudes_csv(r, m)).map_err(io(&p))?;
            }
        }
        if let Some(v) = &c.model_vehicle {
            let d = dir.join("thesis-model-vehicle");
            crate::vehicle::export::export(v, &d).map_err(io(&d))?;
        }
    }
    let manifest = Manifest {
        seed,
        vehicle: given.name.clone(),
        cases: cases.iter().map(|c| c.manifest.clone()).collect(),
    };
    let p = dir.join("manifest.json");
    let text = serde_json::to_string_pretty(&manifest).unwrap_or_default();
    std::fs::write(&p, text).map_err(io(&p))?;
    Ok(p)
}
