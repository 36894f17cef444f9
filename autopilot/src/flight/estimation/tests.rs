//! Behaviour tests of the estimator on the synthetic flight of [`super::synthetic`].

use std::path::Path;

use nalgebra::{UnitQuaternion, Vector3};

use super::config::DEFAULT_TOML;
use super::synthetic::{
    self, CLIMB_END_S, DT_S, END_S, GROUND_ALT_M, HOVER_END_S, Noise, Step, TAKEOFF_S, Truth,
};
use super::{Estimate, Estimator, EstimatorConfig};

/// Run the estimator over `steps`.
fn run(config: EstimatorConfig, steps: &[Step]) -> Vec<Estimate> {
    let mut est = Estimator::new(config);
    steps
        .iter()
        .map(|s| est.update(&s.frame, DT_S, s.landed))
        .collect()
}

fn default_flight(seed: u64) -> Vec<Step> {
    synthetic::flight(seed, &Noise::default())
}

fn att_error_deg(e: &Estimate, t: &Truth) -> f64 {
    let [r, p, y] = e.state.euler_rad;
    UnitQuaternion::from_euler_angles(r, p, y)
        .angle_to(&t.att)
        .to_degrees()
}

fn pos_error(e: &Estimate, t: &Truth) -> Vector3<f64> {
    Vector3::from(e.state.pos_ned_m) - t.pos_ned_m
}

fn rms(values: impl Iterator<Item = f64>) -> f64 {
    let (sum, n) = values.fold((0.0, 0usize), |(s, n), v| (s + v * v, n + 1));
    if n == 0 { 0.0 } else { (sum / n as f64).sqrt() }
}

/// Pairs of (estimate, step) with the truth time in `[from, to)`.
fn window<'a>(
    est: &'a [Estimate],
    steps: &'a [Step],
    from: f64,
    to: f64,
) -> impl Iterator<Item = (&'a Estimate, &'a Step)> {
    est.iter()
        .zip(steps)
        .filter(move |(_, s)| s.truth.time_s >= from && s.truth.time_s < to)
}

/// The optical-flow noise floor of the horizontal error: each usable flow sample measures
/// the displacement over its window with σ = d·σ_rate·T per axis, so even with a perfect
/// IMU the position is a random walk of variance Σ (d·σ_rate·T)². Returns the RMS over the
/// run of the resulting 2-axis (horizontal) error.
fn flow_floor_rms(steps: &[Step], flow_rate_std_rad_s: f64) -> f64 {
    let mut var = 0.0;
    let mut sum = 0.0;
    for s in steps {
        if let Some(f) = s.frame.flow.filter(|f| f.quality > 0) {
            var += (f.distance_m * flow_rate_std_rad_s * f.integration_time_s).powi(2);
        }
        sum += 2.0 * var;
    }
    (sum / steps.len() as f64).sqrt()
}

fn all_finite(e: &Estimate) -> bool {
    let s = &e.state;
    s.pos_ned_m
        .iter()
        .chain(&s.vel_ned_m_s)
        .chain(&s.euler_rad)
        .chain(&s.euler_rate_rad_s)
        .chain(&e.gyro_bias_frd_rad_s)
        .chain(&e.accel_bias_frd_m_s2)
        .chain(&e.pos_std_ned_m)
        .chain(&e.vel_std_ned_m_s)
        .chain(&e.att_std_ned_rad)
        .all(|v| v.is_finite())
        && e.baro_ground_alt_m.is_none_or(f64::is_finite)
        && e.height_above_ground_m.is_none_or(f64::is_finite)
}

#[test]
fn attitude_converges_from_a_wrong_initial_roll_and_yaw_and_stays_within_one_degree() {
    let mut steps = default_flight(1);
    // The vehicle is picked up at power-on: the samples used to align see it rolled 15°
    // and yawed 40° away from where it then rests.
    let off = UnitQuaternion::from_euler_angles(15f64.to_radians(), 0.0, 40f64.to_radians());
    for s in steps.iter_mut().take(2) {
        let a = off.inverse() * Vector3::from(s.frame.imu.accel_frd_m_s2);
        s.frame.imu.accel_frd_m_s2 = a.into();
        if let Some(m) = s.frame.mag_frd_gauss {
            s.frame.mag_frd_gauss = Some((off.inverse() * Vector3::from(m)).into());
        }
    }
    let est = run(EstimatorConfig::default(), &steps);
    let first = steps
        .iter()
        .zip(&est)
        .find(|(_, e)| e.status.initialised)
        .map(|(s, e)| att_error_deg(e, &s.truth))
        .unwrap();
    assert!(first > 20.0, "the alignment started {first:.1}° off");
    let converged_s = steps
        .iter()
        .zip(&est)
        .filter(|(s, e)| att_error_deg(e, &s.truth) > 1.0 && s.truth.time_s < TAKEOFF_S)
        .map(|(s, _)| s.truth.time_s)
        .fold(0.0, f64::max);
    let worst = window(&est, &steps, TAKEOFF_S, END_S)
        .map(|(e, s)| att_error_deg(e, &s.truth))
        .fold(0.0, f64::max);
    let rms_deg =
        rms(window(&est, &steps, TAKEOFF_S, END_S).map(|(e, s)| att_error_deg(e, &s.truth)));
    println!(
        "attitude: start {first:.1}° off, < 1° from {converged_s:.3} s, flight worst {worst:.3}°, RMS {rms_deg:.3}°"
    );
    assert!(converged_s < 0.5, "still > 1° off at {converged_s} s");
    assert!(worst < 1.0, "attitude error reached {worst:.3}°");
}

#[test]
fn gyro_bias_estimate_converges_to_the_injected_bias() {
    let steps = default_flight(2);
    let est = run(EstimatorConfig::default(), &steps);
    let rel = |e: &Estimate, s: &Step| {
        (Vector3::from(e.gyro_bias_frd_rad_s) - s.gyro_bias_frd_rad_s).norm()
            / s.gyro_bias_frd_rad_s.norm()
    };
    let i_rest = steps
        .iter()
        .position(|s| s.truth.time_s >= TAKEOFF_S - DT_S / 2.0)
        .unwrap();
    let after_rest = rel(&est[i_rest - 1], &steps[i_rest - 1]);
    let hover_worst = window(&est, &steps, CLIMB_END_S + 2.0, HOVER_END_S)
        .map(|(e, s)| rel(e, s))
        .fold(0.0, f64::max);
    let end = rel(&est[est.len() - 1], &steps[steps.len() - 1]);
    println!(
        "gyro bias error / |bias|: {:.1} % after 1 s landed, worst {:.1} % in hover, {:.1} % at the end; estimate {:?}, truth {:?}",
        100.0 * after_rest,
        100.0 * hover_worst,
        100.0 * end,
        est[est.len() - 1].gyro_bias_frd_rad_s,
        <[f64; 3]>::from(steps[steps.len() - 1].gyro_bias_frd_rad_s)
    );
    assert!(after_rest < 0.2, "after the rest: {after_rest:.3}");
    assert!(hover_worst < 0.2, "in hover: {hover_worst:.3}");
    assert!(end < 0.2, "at the end: {end:.3}");
}

#[test]
fn altitude_error_is_under_two_centimetres_rms_in_hover_and_the_baro_is_calibrated() {
    let steps = default_flight(3);
    let est = run(EstimatorConfig::default(), &steps);
    let hover_rms =
        rms(window(&est, &steps, CLIMB_END_S, HOVER_END_S).map(|(e, s)| pos_error(e, &s.truth).z));
    let worst = window(&est, &steps, 0.0, END_S)
        .map(|(e, s)| pos_error(e, &s.truth).z.abs())
        .fold(0.0, f64::max);
    let baro_at = |t: f64| {
        let (e, _) = window(&est, &steps, t - DT_S, t).last().unwrap();
        e.baro_ground_alt_m.unwrap() - GROUND_ALT_M
    };
    let baro_rest = baro_at(TAKEOFF_S);
    let baro_hover = baro_at(HOVER_END_S);
    let bias_z_at = |t: f64| {
        let (e, s) = window(&est, &steps, t - DT_S, t).last().unwrap();
        e.accel_bias_frd_m_s2[2] - s.accel_bias_frd_m_s2.z
    };
    let (bias_rest, bias_hover) = (bias_z_at(TAKEOFF_S), bias_z_at(HOVER_END_S));
    println!(
        "altitude: hover RMS {:.2} mm, worst {:.2} mm; baro ground error {:.1} mm after the rest, {:.1} mm after the hover; accel z bias error {:.4} / {:.4} m/s²",
        hover_rms * 1e3,
        worst * 1e3,
        baro_rest * 1e3,
        baro_hover * 1e3,
        bias_rest,
        bias_hover
    );
    assert!(bias_rest.abs() < 0.015 && bias_hover.abs() < 0.015);
    assert!(hover_rms < 0.02, "hover RMS {hover_rms}");
    assert!(worst < 0.05, "worst {worst}");
    assert!(
        baro_rest.abs() < 0.04,
        "baro reference after the rest off by {baro_rest}"
    );
    assert!(
        baro_hover.abs() < 0.02,
        "baro reference after the hover off by {baro_hover}"
    );
}

/// Mean over `seeds` flights with `noise` of (3-D RMS error, its flow noise floor).
fn horizontal_errors(noise: &Noise, seeds: std::ops::Range<u64>) -> Vec<(f64, f64)> {
    seeds
        .map(|seed| {
            let steps = synthetic::flight(seed, noise);
            let est = run(EstimatorConfig::default(), &steps);
            let full =
                rms(window(&est, &steps, 0.0, END_S).map(|(e, s)| pos_error(e, &s.truth).norm()));
            (full, flow_floor_rms(&steps, noise.flow_rate_std))
        })
        .collect()
}

fn quadratic_mean(values: impl Iterator<Item = f64>) -> f64 {
    rms(values)
}

#[test]
fn horizontal_error_stays_at_the_optical_flow_noise_floor() {
    // With the simulator's flow (σ 0.05 rad/s per 40 ms sample) nothing observes the
    // horizontal position: it is the integral of a flow velocity whose noise is d·σ, and no
    // estimator can beat that random walk by much (the IMU only helps above ≈ 1 rad/s).
    let runs = horizontal_errors(&Noise::default(), 20..28);
    let err = quadratic_mean(runs.iter().map(|r| r.0));
    let floor = quadratic_mean(runs.iter().map(|r| r.1));
    let worst = runs.iter().map(|r| r.0).fold(0.0, f64::max);
    println!(
        "flow σ 0.05 rad/s: 3-D RMS over 8 flights {:.1} mm (worst flight {:.1} mm), flow floor {:.1} mm",
        err * 1e3,
        worst * 1e3,
        floor * 1e3
    );
    assert!(err < 1.25 * floor, "{err} against a floor of {floor}");
}

#[test]
fn horizontal_position_error_is_under_three_centimetres_rms_with_a_0_02_rad_s_flow() {
    let noise = Noise {
        flow_rate_std: 0.02,
        ..Noise::default()
    };
    let runs = horizontal_errors(&noise, 20..28);
    let err = quadratic_mean(runs.iter().map(|r| r.0));
    let worst = runs.iter().map(|r| r.0).fold(0.0, f64::max);
    let floor = quadratic_mean(runs.iter().map(|r| r.1));
    println!(
        "flow σ 0.02 rad/s: 3-D RMS over 8 flights {:.1} mm (worst flight {:.1} mm), flow floor {:.1} mm",
        err * 1e3,
        worst * 1e3,
        floor * 1e3
    );
    assert!(err < 0.03, "3-D RMS {err}");
}

#[test]
fn flow_without_quality_and_sonar_out_of_range_are_ignored() {
    let steps = default_flight(5);
    let (flow_from, flow_to) = (6.0, 9.0);
    let (sonar_from, sonar_to) = (7.0, 10.0);
    // Bad samples (flow of quality 0 carrying garbage, sonar clipped at its maximum) …
    let mut bad = steps.clone();
    // … and the same flight with those samples missing.
    let mut missing = steps.clone();
    for (b, m) in bad.iter_mut().zip(missing.iter_mut()) {
        let t = b.truth.time_s;
        if (flow_from..flow_to).contains(&t) {
            if let Some(f) = b.frame.flow.as_mut() {
                f.quality = 0;
                f.integrated_xy_rad = [0.5, -0.5];
            }
            m.frame.flow = None;
        }
        if (sonar_from..sonar_to).contains(&t) {
            if let Some(r) = b.frame.range.as_mut() {
                r.distance_m = r.max_distance_m;
            }
            m.frame.range = None;
        }
    }
    let est = run(EstimatorConfig::default(), &bad);
    let reference = run(EstimatorConfig::default(), &missing);
    assert!(
        est.iter()
            .zip(&reference)
            .all(|(a, b)| a.state == b.state && a.status.sonar_active == b.status.sonar_active),
        "the bad samples changed the estimate"
    );
    let worst_z = window(&est, &steps, sonar_from, sonar_to + 1.0)
        .map(|(e, s)| pos_error(e, &s.truth).z.abs())
        .fold(0.0, f64::max);
    // Steps of the altitude estimate beyond what the vertical speed explains.
    let largest_jump = est
        .windows(2)
        .zip(&steps)
        .filter(|(_, s)| s.truth.time_s > CLIMB_END_S && s.truth.time_s < HOVER_END_S)
        .map(|(w, _)| {
            (w[1].state.pos_ned_m[2] - w[0].state.pos_ned_m[2] - w[1].state.vel_ned_m_s[2] * DT_S)
                .abs()
        })
        .fold(0.0, f64::max);
    let sonar_off = window(&est, &steps, sonar_from + 0.6, sonar_to)
        .all(|(e, _)| !e.status.sonar_active && e.height_above_ground_m.is_none());
    let flow_off =
        window(&est, &steps, flow_from + 0.6, flow_to).all(|(e, _)| !e.status.flow_active);
    let back = window(&est, &steps, sonar_to + 0.1, HOVER_END_S)
        .all(|(e, _)| e.status.sonar_active && e.height_above_ground_m.is_some());
    println!(
        "outage: altitude worst {:.1} mm on baro only, largest altitude jump {:.2} mm",
        worst_z * 1e3,
        largest_jump * 1e3
    );
    assert!(
        sonar_off,
        "the sonar was reported active while out of range"
    );
    assert!(flow_off, "the flow was reported active without quality");
    assert!(back, "the sonar did not come back");
    assert!(worst_z < 0.1, "altitude error {worst_z} on baro only");
    assert!(largest_jump < 0.02, "the altitude jumped by {largest_jump}");
    assert!(est.iter().all(all_finite));
}

#[test]
fn non_finite_inputs_do_not_produce_nan() {
    let mut steps = default_flight(6);
    let config = EstimatorConfig {
        use_gps: true,
        ..EstimatorConfig::default()
    };
    for (k, s) in steps.iter_mut().enumerate() {
        if k % 97 == 0 {
            s.frame.imu.accel_frd_m_s2[k % 3] = f64::NAN;
        }
        if k % 89 == 0 {
            s.frame.imu.gyro_frd_rad_s[k % 3] = f64::INFINITY;
        }
        if let Some(m) = s.frame.mag_frd_gauss.as_mut().filter(|_| k % 13 == 0) {
            m[1] = f64::NAN;
        }
        if let Some(b) = s.frame.baro.as_mut().filter(|_| k % 12 == 0) {
            b.pressure_alt_m = f64::NEG_INFINITY;
        }
        if let Some(r) = s.frame.range.as_mut().filter(|_| k % 30 == 0) {
            r.distance_m = f64::NAN;
        }
        if let Some(f) = s.frame.flow.as_mut().filter(|_| k % 24 == 0) {
            f.integrated_xy_rad[0] = f64::NAN;
            f.integration_time_s = f64::NAN;
        }
        if let Some(g) = s.frame.gps.as_mut().filter(|_| k % 40 == 0) {
            g.lat_deg = f64::NAN;
            g.eph_m = f64::INFINITY;
        }
    }
    let mut est = Estimator::new(config);
    let mut out = Vec::new();
    for (k, s) in steps.iter().enumerate() {
        let dt = match k % 211 {
            1 => f64::NAN,
            2 => -1.0,
            3 => f64::INFINITY,
            _ => DT_S,
        };
        out.push(est.update(&s.frame, dt, s.landed));
    }
    let last = out[out.len() - 1];
    let err = pos_error(&last, &steps[steps.len() - 1].truth).norm();
    println!(
        "non-finite inputs: {} rejected, {} recoveries, final position error {:.1} mm",
        last.status.rejected_inputs,
        last.status.recoveries,
        err * 1e3
    );
    assert!(out.iter().all(all_finite), "a NaN came out");
    assert!(last.status.rejected_inputs > 100);
    assert!(err < 0.1, "final error {err}");
}

#[test]
fn landed_pins_velocity_at_zero_and_holds_the_position() {
    // A large accelerometer bias would make the integrated velocity run away.
    let noise = Noise {
        accel_bias_frd: Vector3::new(0.3, -0.3, 0.3),
        ..Noise::default()
    };
    let steps = synthetic::flight(7, &noise);
    let est = run(EstimatorConfig::default(), &steps);
    let constrained: Vec<&Estimate> = est.iter().filter(|e| e.status.landed_constraints).collect();
    assert!(constrained.len() > 400);
    for e in &constrained {
        assert_eq!(e.state.vel_ned_m_s, [0.0; 3]);
        assert_eq!(e.state.pos_ned_m[2], 0.0);
    }
    let first_rest = window(&est, &steps, 0.05, TAKEOFF_S);
    let xy: Vec<[f64; 2]> = first_rest
        .map(|(e, _)| [e.state.pos_ned_m[0], e.state.pos_ned_m[1]])
        .collect();
    assert!(
        xy.windows(2).all(|w| w[0] == w[1]),
        "position moved while landed"
    );
    // After touchdown the hold starts once the settle time has passed.
    let final_rest = window(&est, &steps, synthetic::TOUCHDOWN_S + 0.5, END_S);
    let mut n = 0;
    for (e, _) in final_rest {
        assert!(e.status.landed_constraints);
        n += 1;
    }
    assert!(n > 100);
}

#[test]
fn the_estimate_is_valid_on_the_ground_within_a_fifth_of_a_second() {
    let steps = default_flight(8);
    let mut est = Estimator::new(EstimatorConfig::default());
    assert!(!est.estimate().is_valid());
    let mut valid_at = None;
    for s in &steps {
        let e = est.update(&s.frame, DT_S, s.landed);
        if e.is_valid() && valid_at.is_none() {
            valid_at = Some(s.truth.time_s);
        }
        if s.truth.time_s > TAKEOFF_S {
            break;
        }
    }
    let t = valid_at.unwrap();
    println!("valid after {t:.3} s");
    assert!(t < 0.2, "valid only at {t} s");
}

#[test]
fn euler_rates_are_the_derivatives_of_the_euler_angles() {
    let steps = default_flight(9);
    let est = run(EstimatorConfig::default(), &steps);
    let h = 1e-4;
    let euler = |t: f64| {
        let (r, p, y) = synthetic::truth(t).att.euler_angles();
        Vector3::new(r, p, y)
    };
    let err = rms(
        window(&est, &steps, CLIMB_END_S, HOVER_END_S).map(|(e, s)| {
            let t = s.truth.time_s;
            let d = (euler(t + h) - euler(t - h)) / (2.0 * h);
            (Vector3::from(e.state.euler_rate_rad_s) - d).norm()
        }),
    );
    println!("Euler-rate error RMS {err:.4} rad/s");
    // Gyro noise is 0.0123 rad/s per axis and sample: ≈ 0.021 rad/s over three axes.
    assert!(err < 0.03, "Euler-rate RMS error {err}");
}

#[test]
fn gps_is_ignored_by_default_and_bounds_the_drift_when_enabled() {
    let mut steps = default_flight(10);
    // No flow at all: only GNSS can hold the horizontal position.
    for s in &mut steps {
        if let Some(f) = s.frame.flow.as_mut() {
            f.quality = 0;
        }
    }
    let without: Vec<Step> = steps
        .iter()
        .map(|s| {
            let mut s = *s;
            s.frame.gps = None;
            s
        })
        .collect();
    let a = run(EstimatorConfig::default(), &steps);
    let b = run(EstimatorConfig::default(), &without);
    assert_eq!(a, b, "GPS changed the estimate although use_gps is false");
    let config = EstimatorConfig {
        use_gps: true,
        ..EstimatorConfig::default()
    };
    let c = run(config, &steps);
    let horiz =
        rms(window(&c, &steps, TAKEOFF_S, END_S).map(|(e, s)| pos_error(e, &s.truth).xy().norm()));
    let drift =
        rms(window(&a, &steps, TAKEOFF_S, END_S).map(|(e, s)| pos_error(e, &s.truth).xy().norm()));
    let active = window(&c, &steps, CLIMB_END_S, HOVER_END_S).all(|(e, _)| e.status.gps_active);
    println!(
        "no flow: horizontal RMS {:.1} mm with GPS, {:.1} mm without",
        horiz * 1e3,
        drift * 1e3
    );
    assert!(active, "GPS not reported active");
    assert!(horiz < 0.3, "horizontal RMS with GPS {horiz}");
}

#[test]
fn the_default_toml_is_the_default_config_and_bad_keys_are_named() {
    let path = Path::new("estimator.toml");
    let parsed: EstimatorConfig = config_loader::parse_toml(DEFAULT_TOML, path).unwrap();
    assert_eq!(parsed, EstimatorConfig::default());
    parsed.validate(path).unwrap();

    let unknown = format!("{DEFAULT_TOML}gyro_gain = 1.0\n");
    let err = config_loader::parse_toml::<EstimatorConfig>(&unknown, path).unwrap_err();
    assert!(err.to_string().contains("gyro_gain"), "{err}");

    let missing = DEFAULT_TOML.replace("baro_std_m = 0.1\n", "");
    let err = config_loader::parse_toml::<EstimatorConfig>(&missing, path).unwrap_err();
    assert!(err.to_string().contains("baro_std_m"), "{err}");

    let bad = EstimatorConfig {
        gps_delay_s: 1.0,
        ..EstimatorConfig::default()
    };
    let err = bad.validate(path).unwrap_err();
    assert!(err.to_string().contains("estimator.gps_delay_s"), "{err}");
    let bad = EstimatorConfig {
        sonar_std_m: -0.01,
        ..EstimatorConfig::default()
    };
    let err = bad.validate(path).unwrap_err();
    assert!(err.to_string().contains("estimator.sonar_std_m"), "{err}");
}

/// What `docs/estimation.md` states for 20 flights at one flow noise: 3-D RMS quadratic
/// mean, median, best and worst flight, flow-noise floor (m), and flights under 3 cm.
struct StatedFigures {
    flow_std: f64,
    quadratic_mean_m: f64,
    median_m: f64,
    best_m: f64,
    worst_m: f64,
    floor_m: f64,
    under_3cm: usize,
}

#[test]
fn monte_carlo_over_20_flights_gives_the_figures_of_the_estimation_doc() {
    let stated = [
        StatedFigures {
            flow_std: 0.05,
            quadratic_mean_m: 0.0422,
            median_m: 0.0348,
            best_m: 0.0177,
            worst_m: 0.0808,
            floor_m: 0.0380,
            under_3cm: 10,
        },
        StatedFigures {
            flow_std: 0.02,
            quadratic_mean_m: 0.0181,
            median_m: 0.0131,
            best_m: 0.0091,
            worst_m: 0.0350,
            floor_m: 0.0152,
            under_3cm: 19,
        },
        StatedFigures {
            flow_std: 0.01,
            quadratic_mean_m: 0.0110,
            median_m: 0.0090,
            best_m: 0.0061,
            worst_m: 0.0198,
            floor_m: 0.0076,
            under_3cm: 20,
        },
    ];
    let mut estimator_s = 0.0;
    let mut steps_run = 0usize;
    for doc in &stated {
        let noise = Noise {
            flow_rate_std: doc.flow_std,
            ..Noise::default()
        };
        let mut full = Vec::new();
        let mut floors = Vec::new();
        let mut z_hover = Vec::new();
        let mut att = Vec::new();
        for seed in 100..120 {
            let steps = synthetic::flight(seed, &noise);
            let t0 = std::time::Instant::now();
            let est = run(EstimatorConfig::default(), &steps);
            estimator_s += t0.elapsed().as_secs_f64();
            steps_run += steps.len();
            full.push(rms(
                window(&est, &steps, 0.0, END_S).map(|(e, s)| pos_error(e, &s.truth).norm())
            ));
            floors.push(flow_floor_rms(&steps, doc.flow_std));
            z_hover.push(rms(window(&est, &steps, CLIMB_END_S, HOVER_END_S)
                .map(|(e, s)| pos_error(e, &s.truth).z)));
            att.push(
                window(&est, &steps, TAKEOFF_S, END_S)
                    .map(|(e, s)| att_error_deg(e, &s.truth))
                    .fold(0.0, f64::max),
            );
        }
        let mut sorted = full.clone();
        sorted.sort_by(f64::total_cmp);
        let under_3cm = full.iter().filter(|e| **e < 0.03).count();
        let quadratic = quadratic_mean(full.iter().copied());
        let (median, best, worst) = (
            sorted[sorted.len() / 2],
            sorted[0],
            sorted[sorted.len() - 1],
        );
        let floor = quadratic_mean(floors.iter().copied());
        let hover_z = quadratic_mean(z_hover.iter().copied());
        let worst_att_deg = att.iter().copied().fold(0.0, f64::max);
        println!(
            "flow σ {} rad/s, 20 flights: 3-D RMS quadratic mean {:.1} mm, median {:.1} mm, best {:.1} mm, worst {:.1} mm, {under_3cm}/20 under 3 cm, flow floor {:.1} mm; hover altitude RMS {:.1} mm; worst attitude {:.2}°",
            doc.flow_std,
            quadratic * 1e3,
            median * 1e3,
            best * 1e3,
            worst * 1e3,
            floor * 1e3,
            hover_z * 1e3,
            worst_att_deg,
        );
        // The flights are seeded, so the figures repeat exactly; the margins (5 % on the
        // errors, 1 % on the floor, which depends on the noise draws only, 2 flights on the
        // count) let an estimator change that moves them a little pass, and catch one that
        // makes the doc wrong.
        for (what, got, want) in [
            ("quadratic mean", quadratic, doc.quadratic_mean_m),
            ("median", median, doc.median_m),
            ("best", best, doc.best_m),
            ("worst", worst, doc.worst_m),
        ] {
            assert!(
                (got - want).abs() <= 0.05 * want,
                "flow σ {}: {what} {got:.4} m, the doc says {want} m",
                doc.flow_std
            );
        }
        assert!(
            (floor - doc.floor_m).abs() <= 0.01 * doc.floor_m,
            "flow σ {}: floor {floor:.4} m, the doc says {} m",
            doc.flow_std,
            doc.floor_m
        );
        assert!(
            under_3cm.abs_diff(doc.under_3cm) <= 2,
            "flow σ {}: {under_3cm}/20 under 3 cm, the doc says {}",
            doc.flow_std,
            doc.under_3cm
        );
        // "Hover altitude RMS is 2.4 mm and the worst attitude error 0.79°".
        assert!(hover_z < 0.003, "hover altitude RMS {hover_z} m");
        assert!(worst_att_deg < 1.0, "worst attitude {worst_att_deg}°");
    }
    // A cost figure, printed for the doc (wall time: never asserted).
    println!(
        "estimator: {:.1} µs per step",
        estimator_s / steps_run as f64 * 1e6
    );
}

#[test]
fn taking_over_the_accelerometer_bias_keeps_the_specific_force_direction_and_couples_the_tilt() {
    use super::ekf::{Ekf, N, Nominal, Row, idx};
    let g = 9.80665;
    let att = UnitQuaternion::from_euler_angles(0.01, -0.02, 2.0);
    let x = Nominal {
        att,
        vel_ned_m_s: Vector3::zeros(),
        pos_ned_m: Vector3::zeros(),
        gyro_bias_frd_rad_s: Vector3::zeros(),
        accel_bias_frd_m_s2: Vector3::zeros(),
        baro_offset_m: 0.0,
    };
    let mut std = Row::from_element(0.01);
    std[idx::ACCEL_BIAS] = 0.0;
    std[idx::ACCEL_BIAS + 1] = 0.0;
    let mut ekf = Ekf::new(x, &std);
    // A hover: the specific force is the thrust, up along body −z.
    let f = Vector3::new(0.0, 0.0, -g);
    let before = (ekf.x.att * f).normalize();
    let opened_from = ekf.clone();
    let bias = [0.03, -0.02];
    ekf.open_accel_bias_xy(bias, 0.02, g);
    assert_eq!(ekf.x.accel_bias_frd_m_s2.x, 0.03);
    assert_eq!(ekf.x.accel_bias_frd_m_s2.y, -0.02);
    let after = (ekf.x.att * (f - ekf.x.accel_bias_frd_m_s2)).normalize();
    // Second order in b/g (1e-5 rad here).
    assert!(
        (after - before).norm() < 1e-5,
        "{}",
        (after - before).norm()
    );
    // The attitude moved by about |b|/g.
    let moved = ekf.x.att.angle_to(&att);
    assert!((moved - 0.036 / g).abs() < 1e-4, "{moved}");
    // The bias states are open and coupled to the tilt: the uncertainty of the NED
    // horizontal specific force, −[R̂f]×δθ − R̂δb, is what it was before (uncoupled, a
    // 0.02 m/s² bias would add 4e-4 (m/s²)²).
    for axis in 0..2 {
        assert!((ekf.std(idx::ACCEL_BIAS + axis) - 0.02).abs() < 1e-12);
    }
    for row in 0..2 {
        let after = horizontal_force_variance(&ekf, &f, row);
        let before = horizontal_force_variance(&opened_from, &f, row);
        assert!((after - before).abs() < 2e-6, "{before} -> {after}");
    }
    // Closing them leaves the value and drops the uncertainty.
    ekf.close_accel_bias_xy();
    assert_eq!(ekf.x.accel_bias_frd_m_s2.x, 0.03);
    for j in 0..N {
        if j != idx::ACCEL_BIAS {
            assert_eq!(ekf.p[(idx::ACCEL_BIAS, j)], 0.0);
        }
    }
}

/// Variance of the NED north (`row` 0) or east (1) specific force R̂(f − b̂) of `ekf`.
fn horizontal_force_variance(ekf: &super::ekf::Ekf, f: &Vector3<f64>, row: usize) -> f64 {
    use super::ekf::{Row, idx, skew};
    let r = ekf.x.att.to_rotation_matrix().into_inner();
    let f_ned = r * (f - ekf.x.accel_bias_frd_m_s2);
    let s = skew(&f_ned);
    let mut j = Row::zeros();
    for k in 0..3 {
        j[idx::ATT + k] = -s[(row, k)];
        j[idx::ACCEL_BIAS + k] = -r[(row, k)];
    }
    (ekf.p * j).dot(&j)
}

#[test]
fn test_ratios_come_from_the_sensors_fused_in_hover_and_pass_their_gates() {
    // GIVEN the synthetic hover (flow, sonar, baro and magnetometer, no GNSS used)
    let steps = default_flight(4);
    let est = run(EstimatorConfig::default(), &steps);
    let hover: Vec<_> = window(&est, &steps, CLIMB_END_S + 1.0, HOVER_END_S)
        .map(|(e, _)| e.test_ratios)
        .collect();
    // THEN every step has a recent ratio for each of them, none for GNSS
    let series = |f: fn(&super::TestRatios) -> Option<f64>| -> Vec<f64> {
        hover.iter().map(|r| f(r).expect("a recent test")).collect()
    };
    assert!(
        hover
            .iter()
            .all(|r| r.gps_pos.is_none() && r.gps_vel.is_none())
    );
    for (name, values) in [
        ("baro", series(|r| r.baro)),
        ("heading", series(|r| r.heading)),
        ("sonar", series(|r| r.sonar)),
        ("flow", series(|r| r.flow)),
    ] {
        // AND the ratios innovation² / (gate²·S) average about 1/gate² = 0.04 where the
        // filter's noise figures are the sensor's (baro 0.03; the flow, the larger of two
        // axes, 0.06), less where they are generous (heading, sonar 0.01); none is beyond
        // the gate.
        let mean = values.iter().sum::<f64>() / values.len() as f64;
        let max = values.iter().copied().fold(0.0, f64::max);
        println!("{name}: mean test ratio {mean:.4}, max {max:.3}");
        assert!((0.005..0.2).contains(&mean), "{name}: mean {mean}");
        assert!(max < 1.0, "{name}: max {max}");
    }
}
