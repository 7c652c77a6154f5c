//! The data logger between the truth plant and a recording, behaving as real ones do (field
//! notes, "Vehicle data loggers"): every channel comes from an ECU that sends frames at its own
//! period and latency; some pass through a sensor with a first-order lag (fuel from the ECU's
//! filtered estimate or a flow meter, temperatures); some are stamped by a device clock of their
//! own that is offset from the logger's and drifts; the logger writes one row per tick with each
//! channel's mean over the tick or its last frame, loses frames (the channel repeats its last
//! value), loses whole rows (filled in by linear interpolation, as `--resample` does) and
//! quantises more coarsely than the sensors resolve.
//!
//! Guarantees: [`LoggerKind::Ideal`] is the identity (each row holds the truth at the tick, as the
//! generator wrote before it had a logger) and draws nothing from the random stream; every other
//! setting is deterministic in its random stream; the logger never reorders time.

use std::collections::BTreeMap;

use super::Rng;
use crate::recording::Recording;

/// How the logger between truth and recording behaves.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum LoggerKind {
    /// Every channel is the truth at the tick: no latency, lag, hold, drift or loss.
    Ideal,
    /// A production CAN logger: CAN channels averaged over the tick with tens of milliseconds of
    /// latency, fuel rate polled once a second from the ECU's filtered estimate (lag about a
    /// second) through a dongle with its own clock, a few lost frames.
    Typical,
    /// A poor one: last values (aliasing), hundreds of milliseconds of latency, battery signals
    /// and speed from devices with their own drifting clocks, fuel every 2 s through a 2 s lag,
    /// SoC every 5 s, lost frames and rows, coarse quantisation.
    Harsh,
}

impl LoggerKind {
    pub const ALL: [LoggerKind; 3] = [LoggerKind::Ideal, LoggerKind::Typical, LoggerKind::Harsh];

    pub fn name(self) -> &'static str {
        match self {
            LoggerKind::Ideal => "ideal",
            LoggerKind::Typical => "typical",
            LoggerKind::Harsh => "harsh",
        }
    }

    pub fn parse(s: &str) -> Option<LoggerKind> {
        LoggerKind::ALL.into_iter().find(|k| k.name() == s)
    }

    /// Truth steps per logger tick: the plant runs finer than the log so that a tick's mean,
    /// a latency and a lag are sub-tick quantities, as on a vehicle.
    pub fn oversample(self) -> usize {
        match self {
            LoggerKind::Ideal => 1,
            LoggerKind::Typical | LoggerKind::Harsh => 10,
        }
    }
}

/// How a channel's value for a tick is formed from its frames.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Sampling {
    /// The mean of the frames received during the tick (t − Δt, t].
    Mean,
    /// The last frame received by the tick.
    Last,
}

/// Which clock stamps a channel: the logger's (frames stamped on arrival), or a device's own,
/// offset from the logger's and drifting (a separate flow meter, OBD dongle or BMS logger merged
/// by its own time stamps).
#[derive(Debug, Clone, Copy, PartialEq)]
enum Clock {
    Logger,
    Own(usize),
}

/// The device clocks: fuel (OBD dongle or flow meter), battery (BMS logger), wheel speed.
const CLOCKS: usize = 3;
const FUEL_CLOCK: usize = 0;
const BMS_CLOCK: usize = 1;
const SPEED_CLOCK: usize = 2;

/// One channel's path from the truth to the log.
#[derive(Debug, Clone, Copy, PartialEq)]
struct ChannelLog {
    /// Frame period, s (0: faster than the truth's step).
    period_s: f64,
    /// Transport latency from the measurement to the logger, s.
    latency_s: f64,
    /// First-order sensor lag, s (0: none).
    lag_s: f64,
    sampling: Sampling,
    clock: Clock,
    /// The logger's quantum relative to the sensor's.
    quantum_scale: f64,
}

const IDEAL: ChannelLog = ChannelLog {
    period_s: 0.0,
    latency_s: 0.0,
    lag_s: 0.0,
    sampling: Sampling::Last,
    clock: Clock::Logger,
    quantum_scale: 1.0,
};

/// The channels of the generator (the names of `scenarios::SENSORS`).
fn channel(kind: LoggerKind, name: &str) -> ChannelLog {
    let can = |latency_s: f64, sampling: Sampling| ChannelLog {
        period_s: 0.0,
        latency_s,
        lag_s: 0.0,
        sampling,
        clock: Clock::Logger,
        quantum_scale: 1.0,
    };
    match kind {
        LoggerKind::Ideal => IDEAL,
        LoggerKind::Typical => {
            let m = Sampling::Mean;
            match name {
                "v" => can(0.05, m),
                "w_ice" => can(0.03, m),
                "t_mga" | "t_mgb" => can(0.02, m),
                "brake" => can(0.05, m),
                "aux" => ChannelLog {
                    period_s: 0.1,
                    ..can(0.1, m)
                },
                // The BMS broadcasts SoC once a second; the logger keeps the last.
                "soc" => ChannelLog {
                    period_s: 1.0,
                    ..can(0.2, Sampling::Last)
                },
                "i" | "v_batt" => can(0.1, m),
                // OBD-II PID 0x5E, polled once a second through a dongle with its own clock: the
                // ECU's fuel estimate is filtered (about a second).
                "fuel" => ChannelLog {
                    period_s: 1.0,
                    latency_s: 0.3,
                    lag_s: 1.2,
                    sampling: Sampling::Last,
                    clock: Clock::Own(FUEL_CLOCK),
                    quantum_scale: 1.0,
                },
                "temp" => ChannelLog {
                    period_s: 1.0,
                    lag_s: 20.0,
                    ..can(0.5, Sampling::Last)
                },
                _ => can(0.05, m),
            }
        }
        LoggerKind::Harsh => {
            let l = Sampling::Last;
            match name {
                "v" => ChannelLog {
                    clock: Clock::Own(SPEED_CLOCK),
                    quantum_scale: 3.0,
                    ..can(0.25, l)
                },
                "w_ice" => can(0.1, l),
                "t_mga" | "t_mgb" => can(0.05, l),
                "brake" => can(0.1, l),
                "aux" => ChannelLog {
                    period_s: 0.5,
                    ..can(0.3, l)
                },
                "soc" => ChannelLog {
                    period_s: 5.0,
                    clock: Clock::Own(BMS_CLOCK),
                    quantum_scale: 4.0,
                    ..can(0.5, l)
                },
                "i" => ChannelLog {
                    period_s: 0.1,
                    clock: Clock::Own(BMS_CLOCK),
                    quantum_scale: 5.0,
                    ..can(0.3, l)
                },
                "v_batt" => ChannelLog {
                    period_s: 0.1,
                    clock: Clock::Own(BMS_CLOCK),
                    quantum_scale: 4.0,
                    ..can(0.3, l)
                },
                "fuel" => ChannelLog {
                    period_s: 2.0,
                    latency_s: 0.8,
                    lag_s: 2.0,
                    sampling: l,
                    clock: Clock::Own(FUEL_CLOCK),
                    quantum_scale: 10.0,
                },
                "temp" => ChannelLog {
                    period_s: 10.0,
                    lag_s: 60.0,
                    clock: Clock::Own(BMS_CLOCK),
                    ..can(1.0, l)
                },
                _ => ChannelLog {
                    quantum_scale: 2.0,
                    ..can(0.1, l)
                },
            }
        }
    }
}

/// Whether a sample goes through the sensor's lag.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Lag {
    Sensor,
    None,
}

/// A logger with its drawn clock offsets and drifts.
#[derive(Debug, Clone)]
pub struct Logger {
    pub kind: LoggerKind,
    /// Per device clock: (offset s, drift s/s): a channel on it is stamped t·(1 + drift) + offset
    /// late, so the recording shows it delayed by offset + drift·t.
    clocks: [(f64, f64); CLOCKS],
    /// Probability per tick that a channel's frames stop arriving, and the longest such gap.
    stale_rate: f64,
    stale_max_ticks: usize,
    /// Probability per tick that the logger loses the row, and the longest such gap.
    row_drop_rate: f64,
    row_drop_max_ticks: usize,
    /// Per recording drawn from it: the phase of each slow channel's frames.
    rng: Rng,
}

impl Logger {
    /// The logger of `kind`, its clocks drawn from `rng` (nothing is drawn for the ideal one).
    pub fn new(kind: LoggerKind, rng: &mut Rng) -> Logger {
        let mut clocks = [(0.0, 0.0); CLOCKS];
        let (sync_s, drift_ppm, stale_rate, stale_max_ticks, row_drop_rate, row_drop_max_ticks) =
            match kind {
                LoggerKind::Ideal => (0.0, 0.0, 0.0, 0, 0.0, 0),
                LoggerKind::Typical => (0.5, 100.0, 0.001, 3, 0.0, 0),
                LoggerKind::Harsh => (1.0, 500.0, 0.01, 4, 0.003, 3),
            };
        if kind != LoggerKind::Ideal {
            for c in &mut clocks {
                *c = (
                    rng.range(0.0, sync_s),
                    rng.range(-1.0, 1.0) * drift_ppm * 1e-6,
                );
            }
        }
        Logger {
            kind,
            clocks,
            stale_rate,
            stale_max_ticks,
            row_drop_rate,
            row_drop_max_ticks,
            rng: Rng::new(rng.next_u64()),
        }
    }

    /// The logger's quantum relative to the sensor's, for channel `name`.
    pub fn quantum_scale(&self, name: &str) -> f64 {
        channel(self.kind, name).quantum_scale
    }

    /// What a reader of the manifest needs to compare a fitted sensor model with: per recorded
    /// channel, its latency, lag, frame period, and its clock's offset and drift.
    pub fn truth(&self) -> BTreeMap<String, BTreeMap<String, f64>> {
        let mut out = BTreeMap::new();
        for (name, column) in [
            ("v", "v_mps"),
            ("w_ice", "w_ice_radps"),
            ("t_mga", "t_mga_nm"),
            ("t_mgb", "t_mgb_nm"),
            ("soc", "soc_pct"),
            ("i", "i_batt_a"),
            ("v_batt", "v_batt_v"),
            ("fuel", "fuel_gps"),
            ("temp", "temp_c"),
        ] {
            let c = channel(self.kind, name);
            let (offset, drift) = match c.clock {
                Clock::Logger => (0.0, 0.0),
                Clock::Own(i) => self.clocks[i],
            };
            let mean_shift = if c.sampling == Sampling::Mean {
                0.5
            } else {
                0.0
            };
            let m: BTreeMap<String, f64> = [
                ("latency_s", c.latency_s),
                ("lag_s", c.lag_s),
                ("frame_period_s", c.period_s),
                ("clock_offset_s", offset),
                ("clock_drift_ppm", drift * 1e6),
                ("tick_mean_shift_ticks", mean_shift),
            ]
            .into_iter()
            .map(|(k, v)| (k.to_owned(), v))
            .collect();
            out.insert(column.to_owned(), m);
        }
        out
    }

    /// Channel `name`'s clean value at each of `ticks` ticks of step `dt_s`, from its truth
    /// `fine` at step `dt_s / oversample` (sample j at time j·dt_s/oversample).
    pub fn sample(&mut self, name: &str, fine: &[f64], dt_s: f64, ticks: usize) -> Vec<f64> {
        self.sample_through(name, fine, dt_s, ticks, Lag::Sensor)
    }

    /// The same frames' timing without the sensor's lag: what the ECU knew at the frame's
    /// instant (whether the injectors were on, say).
    pub fn sample_unlagged(
        &mut self,
        name: &str,
        fine: &[f64],
        dt_s: f64,
        ticks: usize,
    ) -> Vec<f64> {
        self.sample_through(name, fine, dt_s, ticks, Lag::None)
    }

    fn sample_through(
        &mut self,
        name: &str,
        fine: &[f64],
        dt_s: f64,
        ticks: usize,
        lag: Lag,
    ) -> Vec<f64> {
        let os = self.kind.oversample();
        let mut c = channel(self.kind, name);
        if lag == Lag::None {
            c.lag_s = 0.0;
        }
        if c == IDEAL {
            return (0..ticks)
                .map(|k| fine.get(k * os).copied().unwrap_or(0.0))
                .collect();
        }
        let h = dt_s / os as f64;
        // The sensor's own lag, exact for an input held over each truth step.
        let y: Vec<f64> = if c.lag_s > 0.0 {
            let a = (-h / c.lag_s).exp();
            let mut state = fine.first().copied().unwrap_or(0.0);
            fine.iter()
                .map(|&x| {
                    state = a * state + (1.0 - a) * x;
                    state
                })
                .collect()
        } else {
            fine.to_vec()
        };
        let last_t = (y.len().saturating_sub(1)) as f64 * h;
        let at = |t: f64| -> f64 {
            if y.is_empty() {
                return 0.0;
            }
            let t = t.clamp(0.0, last_t);
            let x = t / h;
            let j = (x.floor() as usize).min(y.len() - 1);
            if j + 1 >= y.len() {
                return y[j];
            }
            let w = x - j as f64;
            y[j] * (1.0 - w) + y[j + 1] * w
        };
        let phase = if c.period_s > h {
            self.rng.range(0.0, c.period_s)
        } else {
            0.0
        };
        // The time the value stamped at logger time t was measured, and the frame it comes from.
        let (offset, drift) = match c.clock {
            Clock::Logger => (0.0, 0.0),
            Clock::Own(i) => self.clocks[i],
        };
        let measured = |t: f64| t - c.latency_s - offset - drift * t;
        let frame = |q: f64| -> f64 {
            if c.period_s > h {
                let m = ((q - phase) / c.period_s).floor();
                phase + m * c.period_s
            } else {
                q
            }
        };
        (0..ticks)
            .map(|k| {
                let t = k as f64 * dt_s;
                match c.sampling {
                    Sampling::Last => at(frame(measured(t))),
                    Sampling::Mean => {
                        // The frames of (t − Δt, t], fast channels: the truth's steps in it.
                        let n = os.max(1);
                        (0..n)
                            .map(|i| at(frame(measured(t - dt_s + (i + 1) as f64 * h))))
                            .sum::<f64>()
                            / n as f64
                    }
                }
            })
            .collect()
    }

    /// Lost frames: from a random tick on, a channel repeats its last logged value for a few
    /// ticks (applied after noise: the logger repeats what it last wrote).
    pub fn stale(&mut self, x: &mut [f64]) {
        if self.stale_rate <= 0.0 {
            return;
        }
        let mut k = 1;
        while k < x.len() {
            if self.rng.uniform() < self.stale_rate {
                let len = 1 + (self.rng.next_u64() as usize) % self.stale_max_ticks.max(1);
                for j in k..(k + len).min(x.len()) {
                    x[j] = x[k - 1];
                }
                k += len;
            } else {
                k += 1;
            }
        }
    }

    /// Lost rows: a few rows dropped, then the recording resampled onto its grid by linear
    /// interpolation (what `phevlab diagnose --resample` does with such a file).
    pub fn drop_rows(&mut self, rec: Recording) -> Recording {
        if self.row_drop_rate <= 0.0 || rec.len() < 3 {
            return rec;
        }
        let n = rec.len();
        let mut keep = vec![true; n];
        let mut k = 1;
        while k + 1 < n {
            if self.rng.uniform() < self.row_drop_rate {
                let len = 1 + (self.rng.next_u64() as usize) % self.row_drop_max_ticks.max(1);
                for flag in keep.iter_mut().take((k + len).min(n - 1)).skip(k) {
                    *flag = false;
                }
                k += len + 1;
            } else {
                k += 1;
            }
        }
        let pick = |v: &Vec<f64>| -> Vec<f64> {
            v.iter()
                .zip(&keep)
                .filter(|(_, k)| **k)
                .map(|(x, _)| *x)
                .collect()
        };
        let opt = |v: &Option<Vec<f64>>| v.as_ref().map(pick);
        let dt = rec.dt_s;
        let thinned = Recording {
            name: rec.name.clone(),
            dt_s: dt,
            time_s: pick(&rec.time_s),
            speed_mps: pick(&rec.speed_mps),
            engine_radps: pick(&rec.engine_radps),
            mga_torque_nm: pick(&rec.mga_torque_nm),
            mgb_torque_nm: pick(&rec.mgb_torque_nm),
            brake_n: pick(&rec.brake_n),
            aux_w: pick(&rec.aux_w),
            soc: pick(&rec.soc),
            current_a: pick(&rec.current_a),
            voltage_v: pick(&rec.voltage_v),
            fuel_gps: pick(&rec.fuel_gps),
            grade_rad: opt(&rec.grade_rad),
            mga_power_w: opt(&rec.mga_power_w),
            mgb_power_w: opt(&rec.mgb_power_w),
            mga_radps: opt(&rec.mga_radps),
            mgb_radps: opt(&rec.mgb_radps),
            engine_torque_nm: opt(&rec.engine_torque_nm),
            output_torque_nm: opt(&rec.output_torque_nm),
            temp_c: opt(&rec.temp_c),
            ignored_columns: rec.ignored_columns.clone(),
        };
        thinned.resampled(dt)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_ideal_logger_is_the_identity_and_draws_nothing() {
        let mut rng = Rng::new(3);
        let before = rng.clone().next_u64();
        let mut l = Logger::new(LoggerKind::Ideal, &mut rng);
        let fine: Vec<f64> = (0..50).map(|k| (k as f64).sin()).collect();
        assert_eq!(l.sample("fuel", &fine, 1.0, 50), fine);
        let mut x = fine.clone();
        l.stale(&mut x);
        assert_eq!(x, fine);
        // Only the logger's own stream was split off.
        assert_ne!(rng.next_u64(), before);
    }

    #[test]
    fn a_typical_fuel_channel_lags_and_is_delayed() {
        let mut rng = Rng::new(5);
        let mut l = Logger::new(LoggerKind::Typical, &mut rng);
        // A step from 0 to 1 g/s at 100 s, truth at 0.1 s.
        let fine: Vec<f64> = (0..3000)
            .map(|j| if j >= 1000 { 1.0 } else { 0.0 })
            .collect();
        let x = l.sample("fuel", &fine, 1.0, 300);
        assert_eq!(x[99], 0.0);
        // Latency, clock offset and a 1.2 s lag: well short of the step two seconds after it...
        assert!(x[102] < 0.9, "{:?}", &x[98..106]);
        // ... and settled ten seconds later.
        assert!((x[115] - 1.0).abs() < 1e-2, "{:?}", &x[110..116]);
        // The mean of a tick of a fast channel is half a tick behind its last value.
        let ramp: Vec<f64> = (0..3000).map(|j| j as f64 * 0.1).collect();
        let t = l.sample("t_mga", &ramp, 1.0, 300);
        assert!(
            (t[200] - (200.0 - 0.5 + 0.05 - 0.02)).abs() < 1e-6,
            "{}",
            t[200]
        );
    }
}
