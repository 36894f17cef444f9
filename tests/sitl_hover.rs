//! The two real processes, over MAVLink: arm, take off to 1 m, hold 10 s of simulated time,
//! land and disarm, with sensor noise on. The altitude must stay within ±5 cm during the
//! hold, and the estimator's position error against the simulator's exact truth must have
//! an RMS below 3 cm.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use e2e::{config_dir, out_dir};
use sitl::fly::{HoverPlan, hover};
use sitl::launcher::{SitlOptions, Speed, free_instance};

#[test]
fn sitl_takes_off_holds_1_m_within_5_cm_lands_and_disarms_with_the_estimator_under_3_cm_rms() {
    let dir = out_dir("hover");
    let mut o = SitlOptions::new(&config_dir());
    o.instance = free_instance().unwrap();
    // 20x real time: the ground station's commands land within a few tenths of a second of
    // simulated time (at --speed max, telemetry at wall-clock rates reaches it only every
    // few simulated seconds, and the flight grows longer than planned on a loaded machine).
    o.speed = Speed::Factor(20.0);
    o.seed = 7;
    let plan = HoverPlan {
        altitude_m: 1.0,
        hold_s: 10.0,
        out_dir: dir.clone(),
        wall_cap_s: 120.0,
    };
    let r = hover(o, &plan).unwrap_or_else(|e| panic!("hover flight failed: {e}"));
    let f = r.figures;
    println!("{r:#?}");
    let (t0, t1) = f.hold_window_s;
    assert!(
        t1 - t0 >= 10.0,
        "hold lasted {:.2} s of simulated time",
        t1 - t0
    );
    assert!(
        f.hold_max_alt_error_m <= 0.05,
        "altitude left 1 m ± 5 cm during the hold: max error {:.1} mm",
        f.hold_max_alt_error_m * 1e3
    );
    assert!(
        f.estimator_rms_m < 0.03,
        "estimator RMS position error {:.1} mm",
        f.estimator_rms_m * 1e3
    );
    assert!(r.times.disarmed_at_s > r.times.land_at_s);
    // Landing at 0.2 m/s from 1 m takes about 5 s, then 2 s to the auto-disarm. Timed from
    // the flight log (exact simulated time): the ground station sees simulated time only
    // as finely as it polls, which at --speed max is seconds.
    let landing_s = f.landing_s;
    assert!(
        (5.0..15.0).contains(&landing_s),
        "landing took {landing_s:.1} s"
    );
}
