//! The driver: turns a speed reference into a requested wheel torque. Two forms:
//!
//! - [`TraceDriver`] tracks a given speed trace (a drive cycle): feed-forward
//!   M_eq·(v_ref(t+Δt) − v)/Δt + F_RL(v, α) (Eq. 2.19 solved for the force), plus a small PI
//!   correction on the tracking error that removes what the feed-forward does not model
//!   (transmission losses the EMS underestimates, saturation).
//! - [`RouteDriver`] makes its own reference on a route (speed limits, stops; traffic lights are
//!   stop signs as in thesis §2.3.3) with an Intelligent-Driver-Model law, the basis of the
//!   thesis's Enhanced Driver Model \[81\]:
//!   a = a_max·[1 − (v/v_0)^δ − (s*/gap)²], s* = s_0 + v·T_h + v·Δv/(2√(a_max·b)),
//!   with the next stop line as a standing leader (Δv = v) and v_0 the style's share of the speed
//!   limit, lowered ahead of a lower limit to √(v_lim² + 2·b·d) so the limit is met at its start.
//!
//! Guarantees: the requested torque is finite; a stopped reference requests no traction (the
//! brakes hold the van); the route driver stops at every stop line, waits its dwell, and reports
//! the route finished only at rest at its end.

use crate::route::Route;

/// Driver aggressiveness (thesis Table 2.3: aggressive / normal / relaxed).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum DriverStyle {
    Aggressive,
    Normal,
    Relaxed,
}

/// IDM parameters of one style.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DriverParameters {
    /// v_0 as a share of the speed limit.
    pub desired_speed_factor: f64,
    /// a_max, m/s².
    pub max_acceleration_mps2: f64,
    /// b, comfortable deceleration, m/s².
    pub comfortable_deceleration_mps2: f64,
    /// T_h, time headway kept to a stop line, s.
    pub time_headway_s: f64,
    /// s_0, distance kept to a stop line when stopped, m (the line is placed s_0 beyond the stop).
    pub standstill_gap_m: f64,
    /// δ, acceleration exponent.
    pub exponent: f64,
    /// Least time stopped at a stop, s (the stop's own dwell is added).
    pub min_dwell_s: f64,
}

impl DriverStyle {
    /// Every style, in the order the command line lists them.
    pub const ALL: [DriverStyle; 3] = [
        DriverStyle::Aggressive,
        DriverStyle::Normal,
        DriverStyle::Relaxed,
    ];

    pub fn name(self) -> &'static str {
        match self {
            DriverStyle::Aggressive => "aggressive",
            DriverStyle::Normal => "normal",
            DriverStyle::Relaxed => "relaxed",
        }
    }

    /// The parameter values (assumptions in the range IDM studies use for passenger cars; the
    /// thesis gives none). Aggressive drives 8 % over the limit, relaxed 8 % under.
    pub fn parameters(self) -> DriverParameters {
        match self {
            DriverStyle::Aggressive => DriverParameters {
                desired_speed_factor: 1.08,
                max_acceleration_mps2: 2.0,
                comfortable_deceleration_mps2: 2.5,
                time_headway_s: 0.8,
                standstill_gap_m: 1.0,
                exponent: 4.0,
                min_dwell_s: 1.0,
            },
            DriverStyle::Normal => DriverParameters {
                desired_speed_factor: 1.0,
                max_acceleration_mps2: 1.4,
                comfortable_deceleration_mps2: 1.8,
                time_headway_s: 1.2,
                standstill_gap_m: 1.5,
                exponent: 4.0,
                min_dwell_s: 2.0,
            },
            DriverStyle::Relaxed => DriverParameters {
                desired_speed_factor: 0.92,
                max_acceleration_mps2: 0.9,
                comfortable_deceleration_mps2: 1.2,
                time_headway_s: 1.6,
                standstill_gap_m: 2.0,
                exponent: 4.0,
                min_dwell_s: 3.0,
            },
        }
    }
}

/// PI gains of the trace driver: small on top of a dead-beat feed-forward.
pub const TRACE_KP_PER_S: f64 = 0.1;
pub const TRACE_KI_PER_S2: f64 = 0.05;
/// The integral's contribution is bounded to this acceleration, m/s² (anti-windup).
pub const TRACE_INTEGRAL_LIMIT_MPS2: f64 = 0.5;

/// Tracks a speed trace.
#[derive(Debug, Clone)]
pub struct TraceDriver {
    equivalent_mass_kg: f64,
    wheel_radius_m: f64,
    integral_mps: f64,
}

impl TraceDriver {
    pub fn new(equivalent_mass_kg: f64, wheel_radius_m: f64) -> TraceDriver {
        TraceDriver {
            equivalent_mass_kg,
            wheel_radius_m,
            integral_mps: 0.0,
        }
    }

    /// Requested T_OUT, N·m, to move from `v` now to `v_ref_next` one step later;
    /// `road_load_n` is F_RL(v, α) (Eqs. 2.21-2.23).
    #[inline]
    pub fn wheel_torque_nm(
        &mut self,
        v_ref_now: f64,
        v_ref_next: f64,
        v: f64,
        road_load_n: f64,
        dt_s: f64,
    ) -> f64 {
        if v_ref_next <= 0.0 && v_ref_now <= 0.0 {
            // Stopped or stopping at a standstill reference: brake to rest, no traction.
            self.integral_mps = 0.0;
            return (self.equivalent_mass_kg * (0.0 - v) / dt_s + road_load_n).min(0.0)
                * self.wheel_radius_m;
        }
        let error = v_ref_now - v;
        let limit = TRACE_INTEGRAL_LIMIT_MPS2 / TRACE_KI_PER_S2;
        self.integral_mps = (self.integral_mps + error * dt_s).clamp(-limit, limit);
        let force_n = self.equivalent_mass_kg
            * ((v_ref_next - v) / dt_s
                + TRACE_KP_PER_S * error
                + TRACE_KI_PER_S2 * self.integral_mps)
            + road_load_n;
        force_n * self.wheel_radius_m
    }
}

/// Generates a reference on a route with the IDM law and requests the torque to follow it.
#[derive(Debug, Clone)]
pub struct RouteDriver<'r> {
    route: &'r Route,
    params: DriverParameters,
    equivalent_mass_kg: f64,
    wheel_radius_m: f64,
    /// Next stop to serve: interior stops in order, then the route end.
    next_stop: usize,
    /// Time left waiting at the current stop, s (None while driving).
    dwell_left_s: Option<f64>,
    /// Speed-limit segment the vehicle is in.
    segment: usize,
    pub finished: bool,
    pub stops_served: usize,
}

/// Within this distance of a stop line and below this speed the vehicle counts as stopped there.
const STOPPED_MPS: f64 = 0.05;
const AT_LINE_M: f64 = 3.0;

impl<'r> RouteDriver<'r> {
    pub fn new(
        route: &'r Route,
        style: DriverStyle,
        equivalent_mass_kg: f64,
        wheel_radius_m: f64,
    ) -> RouteDriver<'r> {
        RouteDriver {
            route,
            params: style.parameters(),
            equivalent_mass_kg,
            wheel_radius_m,
            next_stop: 0,
            dwell_left_s: None,
            segment: 0,
            finished: false,
            stops_served: 0,
        }
    }

    /// Position of the next stop line (an interior stop or the route end) and its dwell.
    fn stop_ahead(&self) -> (f64, f64) {
        let stops = self.route.interior_stops();
        match stops.get(self.next_stop) {
            Some(s) => (s.position_m, s.dwell_s),
            None => (self.route.length_m, 0.0),
        }
    }

    /// v_0 at `s_m`: the style's share of the limit, lowered ahead of lower limits.
    fn desired_speed_mps(&mut self, s_m: f64) -> f64 {
        let limits = &self.route.speed_limits;
        while self.segment + 1 < limits.len() && limits[self.segment + 1].start_m <= s_m {
            self.segment += 1;
        }
        let f = self.params.desired_speed_factor;
        let b = self.params.comfortable_deceleration_mps2;
        let mut v0 = f * limits[self.segment].limit_mps;
        // Look ahead over the next few segments (those within braking reach).
        for seg in limits.iter().skip(self.segment + 1).take(8) {
            let d = seg.start_m - s_m;
            let reach = f * seg.limit_mps;
            if reach < v0 {
                v0 = v0.min((reach * reach + 2.0 * b * d).sqrt());
            }
        }
        v0.max(0.5)
    }

    /// The IDM acceleration at (s, v), m/s², and the reference speed one step ahead.
    /// Also advances the stop bookkeeping (dwell, next stop, finished).
    pub fn reference(&mut self, s_m: f64, v: f64, dt_s: f64) -> (f64, f64) {
        if self.finished {
            return (0.0, 0.0);
        }
        let p = self.params;
        let (stop_m, dwell_s) = self.stop_ahead();
        let gap_to_line = stop_m - s_m;
        if let Some(left) = self.dwell_left_s {
            let left = left - dt_s;
            if left > 1e-9 {
                self.dwell_left_s = Some(left);
                return (0.0, 0.0);
            }
            self.dwell_left_s = None;
            self.next_stop += 1;
            self.stops_served += 1;
        } else if v <= STOPPED_MPS && gap_to_line <= AT_LINE_M {
            if self.next_stop >= self.route.interior_stops().len() {
                self.finished = true;
                return (0.0, 0.0);
            }
            self.dwell_left_s = Some(dwell_s + p.min_dwell_s);
            return (0.0, 0.0);
        }
        let (stop_m, _) = self.stop_ahead();
        let v0 = self.desired_speed_mps(s_m);
        let free = 1.0 - (v / v0).powf(p.exponent);
        // The stop line as a standing leader s_0 beyond the stop, so the van halts at the stop.
        let gap = (stop_m + p.standstill_gap_m - s_m).max(0.1);
        let s_star = p.standstill_gap_m
            + v * p.time_headway_s
            + v * v / (2.0 * (p.max_acceleration_mps2 * p.comfortable_deceleration_mps2).sqrt());
        let interaction = (s_star / gap) * (s_star / gap);
        // Stopping is never harder than physics allows: bound the braking to 3 b.
        let a = (p.max_acceleration_mps2 * (free - interaction))
            .max(-3.0 * p.comfortable_deceleration_mps2);
        let v_next = (v + a * dt_s).max(0.0);
        (a, v_next)
    }

    /// Requested T_OUT, N·m, for the IDM acceleration `a` (Eq. 2.19 solved for the force).
    pub fn wheel_torque_nm(&self, a_mps2: f64, v: f64, road_load_n: f64) -> f64 {
        if self.finished || self.dwell_left_s.is_some() || (a_mps2 <= 0.0 && v <= STOPPED_MPS) {
            return (road_load_n.min(0.0) - 1.0) * self.wheel_radius_m;
        }
        (self.equivalent_mass_kg * a_mps2 + road_load_n) * self.wheel_radius_m
    }
}
