//! Offboard setpoint messages decoded at the edge into the flight code's
//! [`LocalTarget`]: a field its `type_mask` bit ignores, or sent as NaN, is `None`.
//! PX4's receiver (`handle_message_set_position_target_*`) is the model: a global position
//! is used only with all of latitude, longitude and altitude; GLOBAL_INT's altitude is AMSL,
//! GLOBAL_RELATIVE_ALT_INT's is above home.

use mavlink::dialects::common::{
    AttitudeTargetTypemask as AttMask, MANUAL_CONTROL_DATA, MavFrame,
    PositionTargetTypemask as Mask, SET_ATTITUDE_TARGET_DATA, SET_POSITION_TARGET_GLOBAL_INT_DATA,
    SET_POSITION_TARGET_LOCAL_NED_DATA,
};

use crate::flight::guidance::geo::{GeoPoint, LocalFrame as Projection};
use crate::flight::manual::Sticks;
use crate::flight::offboard::{AttitudeTarget, LocalFrame, LocalTarget, Rejection};

/// `value` unless `ignore` is set in `mask` or it is NaN.
fn field(mask: Mask, ignore: Mask, value: f32) -> Option<f64> {
    (!mask.contains(ignore) && !value.is_nan()).then_some(f64::from(value))
}

/// The velocity, acceleration, force bit and yaw fields every setpoint message shares.
fn common(mask: Mask, v: [f32; 3], a: [f32; 3], yaw: f32, yaw_rate: f32) -> LocalTarget {
    LocalTarget {
        pos_m: [None; 3],
        vel_m_s: [
            field(mask, Mask::POSITION_TARGET_TYPEMASK_VX_IGNORE, v[0]),
            field(mask, Mask::POSITION_TARGET_TYPEMASK_VY_IGNORE, v[1]),
            field(mask, Mask::POSITION_TARGET_TYPEMASK_VZ_IGNORE, v[2]),
        ],
        acc_m_s2: [
            field(mask, Mask::POSITION_TARGET_TYPEMASK_AX_IGNORE, a[0]),
            field(mask, Mask::POSITION_TARGET_TYPEMASK_AY_IGNORE, a[1]),
            field(mask, Mask::POSITION_TARGET_TYPEMASK_AZ_IGNORE, a[2]),
        ],
        force: mask.contains(Mask::POSITION_TARGET_TYPEMASK_FORCE_SET),
        yaw_rad: field(mask, Mask::POSITION_TARGET_TYPEMASK_YAW_IGNORE, yaw),
        yaw_rate_rad_s: field(
            mask,
            Mask::POSITION_TARGET_TYPEMASK_YAW_RATE_IGNORE,
            yaw_rate,
        ),
    }
}

/// [`common`] of a setpoint message (both have the same field names).
macro_rules! shared_fields {
    ($m:expr) => {
        common(
            $m.type_mask,
            [$m.vx, $m.vy, $m.vz],
            [$m.afx, $m.afy, $m.afz],
            $m.yaw,
            $m.yaw_rate,
        )
    };
}

/// A SET_POSITION_TARGET_LOCAL_NED: its frame and target.
// BODY_NED and BODY_OFFSET_NED are superseded in the spec, but MAVSDK and MAVROS send them.
#[allow(deprecated)]
pub fn local_ned(
    m: &SET_POSITION_TARGET_LOCAL_NED_DATA,
) -> Result<(LocalFrame, LocalTarget), Rejection> {
    let frame = match m.coordinate_frame {
        MavFrame::MAV_FRAME_LOCAL_NED => LocalFrame::LocalNed,
        MavFrame::MAV_FRAME_LOCAL_OFFSET_NED => LocalFrame::LocalOffsetNed,
        MavFrame::MAV_FRAME_BODY_NED => LocalFrame::BodyNed,
        MavFrame::MAV_FRAME_BODY_OFFSET_NED => LocalFrame::BodyOffsetNed,
        other => return Err(Rejection::Frame(other as u8)),
    };
    let mask = m.type_mask;
    let mut t = shared_fields!(m);
    t.pos_m = [
        field(mask, Mask::POSITION_TARGET_TYPEMASK_X_IGNORE, m.x),
        field(mask, Mask::POSITION_TARGET_TYPEMASK_Y_IGNORE, m.y),
        field(mask, Mask::POSITION_TARGET_TYPEMASK_Z_IGNORE, m.z),
    ];
    Ok((frame, t))
}

/// A SET_POSITION_TARGET_GLOBAL_INT, projected into the local NED frame of `projection`
/// (origin: home).
// The _INT frames are superseded in the spec, but MAVSDK and QGroundControl send them.
#[allow(deprecated)]
pub fn global_int(
    m: &SET_POSITION_TARGET_GLOBAL_INT_DATA,
    projection: &Projection,
) -> Result<LocalTarget, Rejection> {
    let home_alt = projection.origin().alt_amsl_m;
    let alt_amsl = match m.coordinate_frame {
        MavFrame::MAV_FRAME_GLOBAL_INT | MavFrame::MAV_FRAME_GLOBAL => f64::from(m.alt),
        MavFrame::MAV_FRAME_GLOBAL_RELATIVE_ALT_INT | MavFrame::MAV_FRAME_GLOBAL_RELATIVE_ALT => {
            home_alt + f64::from(m.alt)
        }
        other => return Err(Rejection::Frame(other as u8)),
    };
    let mask = m.type_mask;
    let mut t = shared_fields!(m);
    let ignored = Mask::POSITION_TARGET_TYPEMASK_X_IGNORE
        | Mask::POSITION_TARGET_TYPEMASK_Y_IGNORE
        | Mask::POSITION_TARGET_TYPEMASK_Z_IGNORE;
    if !mask.intersects(ignored) && !m.alt.is_nan() {
        let p = projection.to_ned(GeoPoint {
            lat_deg: f64::from(m.lat_int) * 1e-7,
            lon_deg: f64::from(m.lon_int) * 1e-7,
            alt_amsl_m: alt_amsl,
        });
        t.pos_m = p.map(Some);
    }
    Ok(t)
}

/// A SET_ATTITUDE_TARGET: the attitude unless bit 7 ignores it, each body rate unless its
/// bit does, the thrust unless bit 6 does (NaN counts as ignored). A 3D body thrust (bit 5)
/// is a VTOL's: refused.
pub fn attitude(m: &SET_ATTITUDE_TARGET_DATA) -> Result<AttitudeTarget, Rejection> {
    let mask = m.type_mask;
    if mask.contains(AttMask::ATTITUDE_TARGET_TYPEMASK_THRUST_BODY_SET) {
        return Err(Rejection::Attitude("3D body thrust unsupported"));
    }
    let get =
        |ignore: AttMask, v: f32| (!mask.contains(ignore) && !v.is_nan()).then_some(f64::from(v));
    let q = (!mask.contains(AttMask::ATTITUDE_TARGET_TYPEMASK_ATTITUDE_IGNORE)
        && m.q.iter().all(|v| !v.is_nan()))
    .then(|| m.q.map(f64::from));
    Ok(AttitudeTarget {
        q,
        rates_frd_rad_s: [
            get(
                AttMask::ATTITUDE_TARGET_TYPEMASK_BODY_ROLL_RATE_IGNORE,
                m.body_roll_rate,
            ),
            get(
                AttMask::ATTITUDE_TARGET_TYPEMASK_BODY_PITCH_RATE_IGNORE,
                m.body_pitch_rate,
            ),
            get(
                AttMask::ATTITUDE_TARGET_TYPEMASK_BODY_YAW_RATE_IGNORE,
                m.body_yaw_rate,
            ),
        ],
        thrust: get(AttMask::ATTITUDE_TARGET_TYPEMASK_THROTTLE_IGNORE, m.thrust),
    })
}

/// A MANUAL_CONTROL's sticks ([`Sticks::from_manual_control`]); None when an axis is out
/// of its range.
pub fn sticks(m: &MANUAL_CONTROL_DATA) -> Option<Sticks> {
    Sticks::from_manual_control(m.x, m.y, m.z, m.r)
}

#[cfg(test)]
#[allow(clippy::unwrap_used, clippy::expect_used)]
mod tests {
    use super::*;

    fn position_only() -> Mask {
        Mask::POSITION_TARGET_TYPEMASK_VX_IGNORE
            | Mask::POSITION_TARGET_TYPEMASK_VY_IGNORE
            | Mask::POSITION_TARGET_TYPEMASK_VZ_IGNORE
            | Mask::POSITION_TARGET_TYPEMASK_AX_IGNORE
            | Mask::POSITION_TARGET_TYPEMASK_AY_IGNORE
            | Mask::POSITION_TARGET_TYPEMASK_AZ_IGNORE
            | Mask::POSITION_TARGET_TYPEMASK_YAW_RATE_IGNORE
    }

    #[test]
    fn ignore_bits_and_nan_leave_fields_unset() {
        let m = SET_POSITION_TARGET_LOCAL_NED_DATA {
            x: 1.0,
            y: 2.0,
            z: -5.0,
            vx: 9.0,
            yaw: 0.5,
            yaw_rate: f32::NAN,
            type_mask: position_only(),
            coordinate_frame: MavFrame::MAV_FRAME_LOCAL_NED,
            ..SET_POSITION_TARGET_LOCAL_NED_DATA::default()
        };
        let (frame, t) = local_ned(&m).unwrap();
        assert_eq!(frame, LocalFrame::LocalNed);
        assert_eq!(t.pos_m, [Some(1.0), Some(2.0), Some(-5.0)]);
        assert_eq!(t.vel_m_s, [None; 3]);
        assert_eq!(t.yaw_rad, Some(0.5));
        assert_eq!(t.yaw_rate_rad_s, None);
        let nan = SET_POSITION_TARGET_LOCAL_NED_DATA { x: f32::NAN, ..m };
        assert_eq!(local_ned(&nan).unwrap().1.pos_m[0], None);
    }

    #[test]
    #[allow(deprecated)]
    fn unsupported_frames_are_named() {
        let m = SET_POSITION_TARGET_LOCAL_NED_DATA {
            coordinate_frame: MavFrame::MAV_FRAME_GLOBAL_INT,
            ..SET_POSITION_TARGET_LOCAL_NED_DATA::default()
        };
        let r = local_ned(&m).unwrap_err();
        assert_eq!(r.text(), "Offboard setpoint: frame 5 unsupported");
    }

    #[test]
    #[allow(deprecated)]
    fn global_positions_are_projected_with_amsl_or_relative_altitude() {
        let home = GeoPoint {
            lat_deg: 47.0,
            lon_deg: 8.0,
            alt_amsl_m: 488.0,
        };
        let projection = Projection::new(home);
        let m = SET_POSITION_TARGET_GLOBAL_INT_DATA {
            lat_int: 470_000_000,
            lon_int: 80_000_000,
            alt: 5.0,
            type_mask: position_only(),
            coordinate_frame: MavFrame::MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
            ..SET_POSITION_TARGET_GLOBAL_INT_DATA::default()
        };
        let t = global_int(&m, &projection).unwrap();
        let z = t.pos_m[2].unwrap();
        assert!((z + 5.0).abs() < 1e-9, "{z}");
        let amsl = SET_POSITION_TARGET_GLOBAL_INT_DATA {
            alt: 493.0,
            coordinate_frame: MavFrame::MAV_FRAME_GLOBAL_INT,
            ..m
        };
        let z = global_int(&amsl, &projection).unwrap().pos_m[2].unwrap();
        assert!((z + 5.0).abs() < 1e-9, "{z}");
        // Without the altitude, no position at all (PX4).
        let no_z = SET_POSITION_TARGET_GLOBAL_INT_DATA {
            type_mask: position_only() | Mask::POSITION_TARGET_TYPEMASK_Z_IGNORE,
            ..m
        };
        assert_eq!(global_int(&no_z, &projection).unwrap().pos_m, [None; 3]);
    }

    #[test]
    fn an_attitude_target_keeps_what_its_mask_does_not_ignore() {
        // MAVSDK's set_attitude: the rates ignored (bits 0-2), the quaternion and thrust used.
        let m = SET_ATTITUDE_TARGET_DATA {
            q: [1.0, 0.0, 0.0, 0.0],
            body_roll_rate: 3.0,
            thrust: 0.47,
            type_mask: AttMask::ATTITUDE_TARGET_TYPEMASK_BODY_ROLL_RATE_IGNORE
                | AttMask::ATTITUDE_TARGET_TYPEMASK_BODY_PITCH_RATE_IGNORE
                | AttMask::ATTITUDE_TARGET_TYPEMASK_BODY_YAW_RATE_IGNORE,
            ..SET_ATTITUDE_TARGET_DATA::default()
        };
        let t = attitude(&m).unwrap();
        assert_eq!(t.q, Some([1.0, 0.0, 0.0, 0.0]));
        assert_eq!(t.rates_frd_rad_s, [None; 3]);
        assert!((t.thrust.unwrap() - 0.47).abs() < 1e-6);
        // MAVSDK's set_attitude_rate: the attitude ignored (bit 7).
        let rates = SET_ATTITUDE_TARGET_DATA {
            body_yaw_rate: 0.5,
            type_mask: AttMask::ATTITUDE_TARGET_TYPEMASK_ATTITUDE_IGNORE,
            ..m
        };
        let t = attitude(&rates).unwrap();
        assert_eq!(t.q, None);
        assert_eq!(t.rates_frd_rad_s, [Some(3.0), Some(0.0), Some(0.5)]);
        let body = SET_ATTITUDE_TARGET_DATA {
            type_mask: AttMask::ATTITUDE_TARGET_TYPEMASK_THRUST_BODY_SET,
            ..m
        };
        assert!(attitude(&body).is_err());
    }
}
