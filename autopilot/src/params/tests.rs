use std::collections::HashSet;
use std::path::{Path, PathBuf};

use mavlink::dialects::common::{
    MavMessage, MavParamType, MavSeverity, PARAM_REQUEST_LIST_DATA, PARAM_REQUEST_READ_DATA,
    PARAM_SET_DATA, PARAM_VALUE_DATA,
};

use super::file::{self, ParamFileError};
use super::table::{MAX_NAME_LEN, ParamError, ParamTable, ParamType, ParamValue};
use super::wire::{ParamService, decode, encode};
use crate::flight::control::apid::{InitialGainPreset, PidGains};
use crate::flight::control::{Axis, Controller, ControllerKind};
use crate::flight::failsafe::LinkLossAction;
use crate::flight::stack::StackConfig;

fn config() -> StackConfig {
    let path = Path::new(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../config/autopilot/mambo.toml"
    ));
    match StackConfig::load(path) {
        Ok(c) => c,
        Err(e) => panic!("mambo.toml: {e}"),
    }
}

fn service() -> ParamService {
    ParamService::new(1, 1)
}

fn set_msg(name: &str, value: f32, param_type: MavParamType) -> MavMessage {
    MavMessage::PARAM_SET(PARAM_SET_DATA {
        param_value: value,
        target_system: 1,
        target_component: 1,
        param_id: name.into(),
        param_type,
    })
}

fn read_msg(name: &str, index: i16) -> MavMessage {
    MavMessage::PARAM_REQUEST_READ(PARAM_REQUEST_READ_DATA {
        param_index: index,
        target_system: 1,
        target_component: 1,
        param_id: name.into(),
    })
}

fn values(msgs: &[MavMessage]) -> Vec<PARAM_VALUE_DATA> {
    msgs.iter()
        .filter_map(|m| match m {
            MavMessage::PARAM_VALUE(v) => Some(v.clone()),
            _ => None,
        })
        .collect()
}

fn status_texts(msgs: &[MavMessage]) -> Vec<(MavSeverity, String)> {
    msgs.iter()
        .filter_map(|m| match m {
            MavMessage::STATUSTEXT(s) => {
                Some((s.severity, s.text.to_str().unwrap_or("").to_string()))
            }
            _ => None,
        })
        .collect()
}

fn id(v: &PARAM_VALUE_DATA) -> &str {
    v.param_id.to_str().unwrap_or("")
}

/// Every parameter's value, as the table shows it, plus the raw f64s.
fn snapshot(c: &StackConfig) -> Vec<(ParamValue, u64)> {
    ParamTable::defs()
        .iter()
        .map(|d| (d.value(c), d.get_f64(c).to_bits()))
        .collect()
}

fn temp_path(test: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("autopilot-params-{}-{test}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir.join("params.toml")
}

// ---------------------------------------------------------------- table

#[test]
fn the_table_is_sorted_with_unique_upper_case_names_of_at_most_16_chars() {
    let names: Vec<&str> = (0..ParamTable::count())
        .map(|i| ParamTable::name(i).unwrap())
        .collect();
    assert_eq!(
        names.len(),
        101,
        "1 + 6 channels x 10 + 20 general + 14 failsafe and adaptation + 6 manual"
    );
    assert!(names.windows(2).all(|w| w[0] < w[1]), "sorted and unique");
    for (i, n) in names.iter().enumerate() {
        assert!(n.len() <= MAX_NAME_LEN, "{n} too long");
        assert!(
            n.bytes()
                .all(|b| b.is_ascii_uppercase() || b.is_ascii_digit() || b == b'_'),
            "{n}"
        );
        assert_eq!(ParamTable::index_of(n), Some(i as u16));
    }
    assert!(names.contains(&"APID_ROLL_BETA_P") && names.contains(&"APID_PTCH_KD0"));
    assert_eq!(ParamTable::describe().count(), 101);
    assert_eq!(ParamTable::index_of("NOPE"), None);
    assert_eq!(ParamTable::name(101), None);
}

#[test]
fn the_parameters_read_the_config_fields() {
    let c = config();
    assert_eq!(
        ParamTable::get_by_name(&c, "MIS_TAKEOFF_ALT"),
        Some(ParamValue::Real32(1.0))
    );
    assert_eq!(
        ParamTable::get_by_name(&c, "RTL_RETURN_ALT"),
        Some(ParamValue::Real32(1.5))
    );
    assert_eq!(
        ParamTable::get_by_name(&c, "COM_DL_LOSS_T"),
        Some(ParamValue::Int32(10))
    );
    assert_eq!(
        ParamTable::get_by_name(&c, "NAV_DLL_ACT"),
        Some(ParamValue::Int32(0))
    );
    assert_eq!(
        ParamTable::get_by_name(&c, "CTRL_LAW"),
        Some(ParamValue::Int32(0))
    );
    assert_eq!(
        ParamTable::get_by_name(&c, "APID_ROLL_K2"),
        Some(ParamValue::Real32(0.1))
    );
}

#[test]
fn a_real32_and_an_int32_set_write_their_fields() {
    let mut c = config();
    let r = ParamTable::set(&mut c, "MIS_TAKEOFF_ALT", ParamValue::Real32(2.5), true);
    assert_eq!(r, Ok(ParamValue::Real32(2.5)));
    assert_eq!(c.commander.takeoff_altitude_m, 2.5);
    let r = ParamTable::set(&mut c, "NAV_DLL_ACT", ParamValue::Int32(2), true);
    assert_eq!(r, Ok(ParamValue::Int32(2)));
    assert_eq!(c.failsafe.gcs_loss_action, LinkLossAction::Return);
    let r = ParamTable::set(&mut c, "COM_DL_LOSS_T", ParamValue::Int32(30), true);
    assert_eq!(r, Ok(ParamValue::Int32(30)));
    assert_eq!(c.failsafe.gcs_loss_timeout_s, 30.0);
    let r = ParamTable::set(&mut c, "APID_Z_ETA_R", ParamValue::Real32(-0.25), false);
    assert_eq!(r, Ok(ParamValue::Real32(-0.25)));
    assert_eq!(c.controller_config.apid.channels.z.eta_r, -0.25);
}

#[test]
fn refused_sets_leave_the_config_exactly_as_it_was() {
    let mut c = config();
    let before = snapshot(&c);
    let cases = [
        ("MIS_TAKEOFF_ALT", ParamValue::Int32(2)),
        ("MIS_TAKEOFF_ALT", ParamValue::Real32(f32::NAN)),
        ("MIS_TAKEOFF_ALT", ParamValue::Real32(f32::INFINITY)),
        ("MIS_TAKEOFF_ALT", ParamValue::Real32(10.5)),
        ("MIS_TAKEOFF_ALT", ParamValue::Real32(0.0)),
        ("MPC_XY_CRUISE", ParamValue::Real32(5.5)),
        ("APID_LEAK", ParamValue::Real32(-0.1)),
        ("MPC_TKO_SPEED", ParamValue::Real32(2.5)),
        ("MPC_LAND_SPEED", ParamValue::Real32(1.5)),
        ("COM_DL_LOSS_T", ParamValue::Int32(4)),
        ("NAV_DLL_ACT", ParamValue::Int32(4)),
        ("CTRL_LAW", ParamValue::Int32(3)),
        ("APID_X_K1", ParamValue::Real32(0.0)),
        ("APID_YAW_BETA_P", ParamValue::Real32(-1.0)),
        ("APID_YAW_KP0", ParamValue::Real32(2e4)),
        ("NOT_A_PARAM", ParamValue::Real32(1.0)),
    ];
    for (name, v) in cases {
        assert!(
            ParamTable::set(&mut c, name, v, false).is_err(),
            "{name} {v:?}"
        );
    }
    assert_eq!(snapshot(&c), before);
    assert!(c.controller_config.apid.channels.yaw.kp0.is_none());
}

#[test]
fn each_refusal_names_its_reason() {
    let mut c = config();
    let set = |c: &mut StackConfig, n: &str, v| ParamTable::set(c, n, v, false);
    assert_eq!(
        set(&mut c, "MIS_TAKEOFF_ALT", ParamValue::Int32(2)),
        Err(ParamError::WrongType {
            expected: ParamType::Real32
        })
    );
    assert_eq!(
        set(
            &mut c,
            "MIS_TAKEOFF_ALT",
            ParamValue::Real32(f32::NEG_INFINITY)
        ),
        Err(ParamError::NotFinite)
    );
    assert_eq!(
        set(&mut c, "MIS_TAKEOFF_ALT", ParamValue::Real32(11.0)),
        Err(ParamError::OutOfRange {
            min: 0.0,
            max: 10.0,
            min_exclusive: true
        })
    );
    assert_eq!(
        set(&mut c, "COM_DL_LOSS_T", ParamValue::Int32(301)),
        Err(ParamError::OutOfRange {
            min: 5.0,
            max: 300.0,
            min_exclusive: false
        })
    );
    assert_eq!(
        set(&mut c, "FOO", ParamValue::Int32(1)),
        Err(ParamError::UnknownName)
    );
    // The upper bound of MIS_TAKEOFF_ALT is the configured max altitude.
    c.commander.max_altitude_m = 3.0;
    assert!(set(&mut c, "MIS_TAKEOFF_ALT", ParamValue::Real32(3.5)).is_err());
    assert!(set(&mut c, "MIS_TAKEOFF_ALT", ParamValue::Real32(3.0)).is_ok());
}

#[test]
fn ctrl_law_is_refused_while_armed_and_accepted_disarmed() {
    let mut c = config();
    assert_eq!(
        ParamTable::set(&mut c, "CTRL_LAW", ParamValue::Int32(1), true),
        Err(ParamError::NotWhileArmed)
    );
    assert_eq!(c.controller, ControllerKind::Apid);
    assert_eq!(
        ParamTable::set(&mut c, "CTRL_LAW", ParamValue::Int32(2), false),
        Ok(ParamValue::Int32(2))
    );
    assert_eq!(c.controller, ControllerKind::Tanh);
    // The APID gains only take effect at a take-off, so they are ground-only too.
    assert_eq!(
        ParamTable::set(&mut c, "APID_X_BETA_P", ParamValue::Real32(2.0), true),
        Err(ParamError::NotWhileArmed)
    );
}

#[test]
fn initial_gain_parameters_show_the_preset_until_overridden() {
    let mut c = config();
    let preset = InitialGainPreset::Parrot.gains(Axis::Roll, c.controller_config.apid.mapping);
    assert_eq!(
        ParamTable::get_by_name(&c, "APID_ROLL_KP0"),
        Some(ParamValue::Real32(preset.kp as f32))
    );
    ParamTable::set(&mut c, "APID_ROLL_KP0", ParamValue::Real32(0.5), false).unwrap();
    assert_eq!(c.controller_config.apid.channels.roll.kp0, Some(0.5));
    assert_eq!(c.controller_config.apid.channels.roll.ki0, None);
    assert_eq!(
        ParamTable::get_by_name(&c, "APID_ROLL_KP0"),
        Some(ParamValue::Real32(0.5))
    );
}

#[test]
fn the_initial_gain_override_changes_the_apid_channels_starting_gains() {
    let mut c = config();
    let start = |c: &StackConfig, axis| {
        Controller::new(ControllerKind::Apid, &c.controller_config, c.nominal)
            .apid_channel(axis)
            .map(|ch| ch.gains())
    };
    let preset = InitialGainPreset::Parrot.gains(Axis::Z, c.controller_config.apid.mapping);
    assert_eq!(start(&c, Axis::Z), Some(preset));
    ParamTable::set(&mut c, "APID_Z_KP0", ParamValue::Real32(1.25), false).unwrap();
    ParamTable::set(&mut c, "APID_Z_KD0", ParamValue::Real32(-0.5), false).unwrap();
    assert_eq!(
        start(&c, Axis::Z),
        Some(PidGains {
            kp: 1.25,
            ki: preset.ki,
            kd: -0.5
        })
    );
    // Other channels keep the preset.
    let x = InitialGainPreset::Parrot.gains(Axis::X, c.controller_config.apid.mapping);
    assert_eq!(start(&c, Axis::X), Some(x));
}

// ---------------------------------------------------------------- wire

#[test]
fn an_int32_travels_as_its_bits_not_its_value() {
    let (f, t) = encode(ParamValue::Int32(2));
    assert_eq!(t, MavParamType::MAV_PARAM_TYPE_INT32);
    assert_eq!(f.to_bits(), 2);
    assert_ne!(f, 2.0);
    assert_eq!(decode(f, t), Ok(ParamValue::Int32(2)));
    let (f, t) = encode(ParamValue::Int32(-7));
    assert_eq!(f.to_bits(), (-7i32) as u32);
    assert_eq!(decode(f, t), Ok(ParamValue::Int32(-7)));
    let (f, t) = encode(ParamValue::Real32(1.5));
    assert_eq!((f, t), (1.5, MavParamType::MAV_PARAM_TYPE_REAL32));
    assert_eq!(decode(f, t), Ok(ParamValue::Real32(1.5)));
    assert_eq!(
        decode(1.0, MavParamType::MAV_PARAM_TYPE_UINT8),
        Err(ParamError::UnsupportedType)
    );
}

#[test]
fn request_list_sends_every_parameter_once_with_count_and_index() {
    let mut c = config();
    let msg = MavMessage::PARAM_REQUEST_LIST(PARAM_REQUEST_LIST_DATA {
        target_system: 1,
        target_component: 1,
    });
    let reply = service().handle(&mut c, false, &msg);
    let vals = values(&reply.messages);
    let n = ParamTable::count();
    assert_eq!(vals.len(), usize::from(n));
    assert_eq!(reply.messages.len(), vals.len());
    let mut names = HashSet::new();
    for (i, v) in vals.iter().enumerate() {
        assert_eq!(v.param_index, i as u16);
        assert_eq!(v.param_count, n);
        assert!(id(v).len() <= 16 && !id(v).is_empty());
        assert!(names.insert(id(v).to_string()), "duplicate {}", id(v));
        let kind = ParamTable::kind(v.param_index).unwrap();
        assert_eq!(v.param_type, super::wire::mav_type(kind));
    }
    let alt = vals.iter().find(|v| id(v) == "MIS_TAKEOFF_ALT").unwrap();
    assert_eq!(
        (alt.param_value, alt.param_type),
        (1.0, MavParamType::MAV_PARAM_TYPE_REAL32)
    );
    let loss = vals.iter().find(|v| id(v) == "COM_DL_LOSS_T").unwrap();
    assert_eq!(loss.param_value.to_bits(), 10);
}

#[test]
fn request_read_answers_by_name_and_by_index_and_ignores_unknowns() {
    let mut c = config();
    let mut s = service();
    let by_name = values(
        &s.handle(&mut c, false, &read_msg("RTL_RETURN_ALT", -1))
            .messages,
    );
    assert_eq!(by_name.len(), 1);
    assert_eq!(id(&by_name[0]), "RTL_RETURN_ALT");
    assert_eq!(by_name[0].param_value, 1.5);
    let index = ParamTable::index_of("RTL_RETURN_ALT").unwrap();
    assert_eq!(by_name[0].param_index, index);

    // By index the name is ignored.
    let by_index = values(
        &s.handle(&mut c, false, &read_msg("IGNORED", index as i16))
            .messages,
    );
    assert_eq!(by_index, by_name);

    assert!(
        s.handle(&mut c, false, &read_msg("NO_SUCH", -1))
            .messages
            .is_empty()
    );
    assert!(
        s.handle(&mut c, false, &read_msg("", 500))
            .messages
            .is_empty()
    );
    assert!(
        s.handle(&mut c, false, &read_msg("", -2))
            .messages
            .is_empty()
    );
}

#[test]
fn a_full_16_character_name_without_nul_is_found() {
    let mut c = config();
    let reply = service().handle(&mut c, false, &read_msg("APID_ROLL_BETA_P", -1));
    let v = values(&reply.messages);
    assert_eq!(v.len(), 1);
    assert_eq!(id(&v[0]), "APID_ROLL_BETA_P");
}

#[test]
fn an_accepted_set_echoes_the_new_value_and_reports_the_change() {
    let mut c = config();
    let mut s = service();
    let msg = set_msg("MIS_TAKEOFF_ALT", 2.5, MavParamType::MAV_PARAM_TYPE_REAL32);
    let reply = s.handle(&mut c, true, &msg);
    let v = values(&reply.messages);
    assert_eq!(reply.messages.len(), 1);
    assert_eq!(id(&v[0]), "MIS_TAKEOFF_ALT");
    assert_eq!(
        (v[0].param_value, v[0].param_type),
        (2.5, MavParamType::MAV_PARAM_TYPE_REAL32)
    );
    assert_eq!(reply.changed, Some("MIS_TAKEOFF_ALT"));
    assert_eq!(c.commander.takeoff_altitude_m, 2.5);
    // A retry of the same set is answered the same, but changes nothing.
    let again = s.handle(&mut c, true, &msg);
    assert_eq!(values(&again.messages), v);
    assert_eq!(again.changed, None);
}

#[test]
fn a_bytewise_int32_set_is_decoded_from_the_bits() {
    let mut c = config();
    let (f, t) = encode(ParamValue::Int32(3));
    let reply = service().handle(&mut c, false, &set_msg("NAV_DLL_ACT", f, t));
    assert_eq!(c.failsafe.gcs_loss_action, LinkLossAction::Land);
    let v = values(&reply.messages);
    assert_eq!(v[0].param_value.to_bits(), 3);
    assert_eq!(v[0].param_type, MavParamType::MAV_PARAM_TYPE_INT32);
    assert_eq!(reply.changed, Some("NAV_DLL_ACT"));
}

#[test]
fn a_set_with_the_wrong_type_echoes_the_unchanged_value_and_warns() {
    let mut c = config();
    let (f, t) = encode(ParamValue::Int32(2));
    let reply = service().handle(&mut c, false, &set_msg("MIS_TAKEOFF_ALT", f, t));
    let v = values(&reply.messages);
    assert_eq!(v.len(), 1);
    assert_eq!(
        (v[0].param_value, v[0].param_type),
        (1.0, MavParamType::MAV_PARAM_TYPE_REAL32)
    );
    let texts = status_texts(&reply.messages);
    assert_eq!(texts.len(), 1);
    assert_eq!(texts[0].0, MavSeverity::MAV_SEVERITY_WARNING);
    assert!(texts[0].1.contains("MIS_TAKEOFF_ALT"), "{}", texts[0].1);
    assert!(texts[0].1.contains("expected REAL32"), "{}", texts[0].1);
    assert_eq!(reply.changed, None);
    assert_eq!(c.commander.takeoff_altitude_m, 1.0);
}

#[test]
fn nan_infinite_and_out_of_range_sets_are_refused_on_the_wire() {
    let mut c = config();
    let mut s = service();
    let real = MavParamType::MAV_PARAM_TYPE_REAL32;
    for (value, reason) in [
        (f32::NAN, "value not finite"),
        (f32::INFINITY, "value not finite"),
        (20.0, "out of range (0, 10]"),
        (-1.0, "out of range (0, 10]"),
    ] {
        let reply = s.handle(&mut c, false, &set_msg("RTL_RETURN_ALT", value, real));
        let v = values(&reply.messages);
        assert_eq!(v.len(), 1, "{value}");
        assert_eq!(v[0].param_value, 1.5, "{value}: unchanged value echoed");
        let t = status_texts(&reply.messages);
        assert_eq!(t.len(), 1);
        assert_eq!(t[0].1, format!("Param RTL_RETURN_ALT: {reason}"));
        assert_eq!(reply.changed, None);
    }
    assert_eq!(c.guidance.rtl_return_alt_m, 1.5);
}

#[test]
fn ctrl_law_set_while_armed_is_refused_on_the_wire() {
    let mut c = config();
    let (f, t) = encode(ParamValue::Int32(1));
    let mut s = service();
    let reply = s.handle(&mut c, true, &set_msg("CTRL_LAW", f, t));
    assert_eq!(values(&reply.messages)[0].param_value.to_bits(), 0);
    assert_eq!(
        status_texts(&reply.messages)[0].1,
        "Param CTRL_LAW: not while armed"
    );
    assert_eq!(c.controller, ControllerKind::Apid);
    let reply = s.handle(&mut c, false, &set_msg("CTRL_LAW", f, t));
    assert_eq!(values(&reply.messages)[0].param_value.to_bits(), 1);
    assert_eq!(reply.changed, Some("CTRL_LAW"));
    assert_eq!(c.controller, ControllerKind::Sta);
}

#[test]
fn a_set_of_an_unknown_name_gives_only_a_statustext() {
    let mut c = config();
    let reply = service().handle(
        &mut c,
        false,
        &set_msg("NO_SUCH", 1.0, MavParamType::MAV_PARAM_TYPE_REAL32),
    );
    assert_eq!(reply.messages.len(), 1);
    assert_eq!(
        status_texts(&reply.messages),
        vec![(
            MavSeverity::MAV_SEVERITY_WARNING,
            "Param NO_SUCH: unknown parameter".to_string()
        )]
    );
}

#[test]
fn requests_for_another_system_or_component_are_ignored_and_zero_means_us() {
    let mut c = config();
    let mut s = service();
    let list = |ts, tc| {
        MavMessage::PARAM_REQUEST_LIST(PARAM_REQUEST_LIST_DATA {
            target_system: ts,
            target_component: tc,
        })
    };
    assert!(s.handle(&mut c, false, &list(2, 1)).messages.is_empty());
    assert!(s.handle(&mut c, false, &list(1, 190)).messages.is_empty());
    assert_eq!(s.handle(&mut c, false, &list(0, 0)).messages.len(), 101);
    let mut set = PARAM_SET_DATA {
        param_value: 3.0,
        target_system: 7,
        target_component: 1,
        param_id: "MIS_TAKEOFF_ALT".into(),
        param_type: MavParamType::MAV_PARAM_TYPE_REAL32,
    };
    let reply = s.handle(&mut c, false, &MavMessage::PARAM_SET(set.clone()));
    assert!(reply.messages.is_empty() && reply.changed.is_none());
    assert_eq!(c.commander.takeoff_altitude_m, 1.0);
    set.target_system = 0;
    set.target_component = 0;
    let reply = s.handle(&mut c, false, &MavMessage::PARAM_SET(set));
    assert_eq!(reply.changed, Some("MIS_TAKEOFF_ALT"));
}

// ---------------------------------------------------------------- file

#[test]
fn save_then_load_gives_back_every_value_bit_for_bit() {
    let path = temp_path("roundtrip");
    let mut c = config();
    ParamTable::set(&mut c, "MIS_TAKEOFF_ALT", ParamValue::Real32(0.3), false).unwrap();
    ParamTable::set(&mut c, "CTRL_LAW", ParamValue::Int32(1), false).unwrap();
    ParamTable::set(&mut c, "APID_PTCH_KI0", ParamValue::Real32(-1e-7), false).unwrap();
    c.controller_config.apid.channels.x.k2 = 0.1 + 0.2; // a value with a long expansion
    file::save(&path, &c).unwrap();
    assert!(!path.with_file_name("params.toml.tmp").exists());

    let mut fresh = config();
    let n = file::load(&path, &mut fresh).unwrap();
    assert_eq!(n, 101);
    assert_eq!(snapshot(&fresh), snapshot(&c));
    assert_eq!(fresh.controller, ControllerKind::Sta);
    assert_eq!(fresh.controller_config.apid.channels.x.k2, 0.1 + 0.2);
    assert_eq!(file::render(&fresh), file::render(&c));
    let _ = std::fs::remove_dir_all(path.parent().unwrap());
}

#[test]
fn a_save_that_fails_before_the_rename_leaves_the_old_file_whole() {
    let path = temp_path("failed-save");
    let mut old = config();
    ParamTable::set(&mut old, "MIS_TAKEOFF_ALT", ParamValue::Real32(0.75), false).unwrap();
    file::save(&path, &old).unwrap();
    let before = std::fs::read(&path).unwrap();
    // The temporary file cannot be created (a folder of its name stands there), as when the
    // disk is full or read-only: the save fails and the old file is untouched.
    let tmp = path.with_file_name("params.toml.tmp");
    std::fs::create_dir(&tmp).unwrap();
    let mut new = config();
    ParamTable::set(&mut new, "MIS_TAKEOFF_ALT", ParamValue::Real32(2.5), false).unwrap();
    let err = file::save(&path, &new).unwrap_err();
    assert!(
        matches!(&err, ParamFileError::Write { path: p, .. } if *p == tmp),
        "{err}"
    );
    assert_eq!(std::fs::read(&path).unwrap(), before);
    let mut loaded = config();
    file::load(&path, &mut loaded).unwrap();
    assert_eq!(loaded.commander.takeoff_altitude_m, f64::from(0.75f32));
    let _ = std::fs::remove_dir_all(path.parent().unwrap());
}

#[test]
fn a_torn_temporary_file_left_by_a_killed_save_is_ignored_and_replaced() {
    let path = temp_path("killed-save");
    let mut old = config();
    ParamTable::set(&mut old, "MIS_TAKEOFF_ALT", ParamValue::Real32(0.75), false).unwrap();
    file::save(&path, &old).unwrap();
    // A process killed while writing FILE.tmp leaves half a file beside the real one.
    let tmp = path.with_file_name("params.toml.tmp");
    let text = file::render(&old);
    std::fs::write(&tmp, &text[..text.len() / 2]).unwrap();
    let mut loaded = config();
    assert_eq!(
        file::load(&path, &mut loaded).unwrap(),
        ParamTable::describe().count()
    );
    assert_eq!(loaded.commander.takeoff_altitude_m, f64::from(0.75f32));
    // The next save writes over the leftover and renames it into place.
    let mut new = config();
    ParamTable::set(&mut new, "MIS_TAKEOFF_ALT", ParamValue::Real32(2.5), false).unwrap();
    file::save(&path, &new).unwrap();
    assert!(!tmp.exists());
    assert_eq!(std::fs::read_to_string(&path).unwrap(), file::render(&new));
    let _ = std::fs::remove_dir_all(path.parent().unwrap());
}

#[test]
fn a_missing_file_applies_nothing() {
    let path = temp_path("missing");
    let mut c = config();
    let before = snapshot(&c);
    assert_eq!(file::load(&path, &mut c).unwrap(), 0);
    assert_eq!(snapshot(&c), before);
}

#[test]
fn a_partial_file_applies_only_its_keys_and_accepts_an_integer_for_a_real() {
    let path = temp_path("partial");
    std::fs::write(
        &path,
        "# hand-written\nMIS_TAKEOFF_ALT = 2\nNAV_DLL_ACT = 1 # hold\n",
    )
    .unwrap();
    let mut c = config();
    assert_eq!(file::load(&path, &mut c).unwrap(), 2);
    assert_eq!(c.commander.takeoff_altitude_m, 2.0);
    assert_eq!(c.failsafe.gcs_loss_action, LinkLossAction::Hold);
    assert_eq!(c.guidance.rtl_return_alt_m, 1.5);
}

fn load_err(test: &str, text: &str) -> (ParamFileError, bool) {
    let path = temp_path(test);
    std::fs::write(&path, text).unwrap();
    let mut c = config();
    let before = snapshot(&c);
    let err = file::load(&path, &mut c).unwrap_err();
    (err, snapshot(&c) == before)
}

#[test]
fn a_malformed_file_is_an_error_naming_the_key_and_line_and_changes_nothing() {
    // COM_DISARM_LAND sorts before MIS_TAKEOFF_ALT: it is applied to the copy first, and
    // must not leak into the config when the later key fails.
    let (err, unchanged) = load_err(
        "range",
        "# header\nCOM_DISARM_LAND = 5.0\nMIS_TAKEOFF_ALT = 50.0\n",
    );
    assert!(unchanged);
    match &err {
        ParamFileError::Invalid {
            key, line, reason, ..
        } => {
            assert_eq!((key.as_str(), *line), ("MIS_TAKEOFF_ALT", 3));
            assert!(matches!(reason, ParamError::OutOfRange { max, .. } if *max == 10.0));
        }
        e => panic!("{e}"),
    }
    assert!(
        err.to_string().contains(":3: parameter `MIS_TAKEOFF_ALT`"),
        "{err}"
    );

    let (err, unchanged) = load_err("type", "CTRL_LAW = 1.5\n");
    assert!(unchanged);
    assert!(matches!(
        err,
        ParamFileError::Invalid { ref key, line: 1, reason: ParamError::WrongType { expected: ParamType::Int32 }, .. } if key == "CTRL_LAW"
    ));

    let (err, unchanged) = load_err("unknown", "RTL_RETURN_ALT = 2.0\nFOO_BAR = 1\n");
    assert!(unchanged);
    assert!(matches!(
        err,
        ParamFileError::Invalid { ref key, line: 2, reason: ParamError::UnknownName, .. } if key == "FOO_BAR"
    ));

    let (err, unchanged) = load_err("string", "RTL_RETURN_ALT = \"high\"\n");
    assert!(unchanged);
    assert!(matches!(
        err,
        ParamFileError::Invalid {
            reason: ParamError::WrongType {
                expected: ParamType::Real32
            },
            ..
        }
    ));

    let (err, unchanged) = load_err("syntax", "RTL_RETURN_ALT = = 2\n");
    assert!(unchanged);
    assert!(matches!(err, ParamFileError::Parse(_)), "{err}");
}

#[test]
fn range_texts_read_as_before_and_name_the_bounds_that_are_checked() {
    let text = |name: &str| {
        ParamTable::describe()
            .find(|p| p.name == name)
            .map(|p| p.range)
            .unwrap()
    };
    assert_eq!(text("BAT1_CAPACITY"), "[1, 100000]");
    assert_eq!(text("COM_EST_LOSS_T"), "[0.1, 10]");
    assert_eq!(text("GF_MAX_HOR_DIST"), "[0, 10000], 0 = no limit");
    assert_eq!(text("MIS_TAKEOFF_ALT"), "(0, commander.max_altitude_m]");
    assert_eq!(text("APID_X_ETA_R"), "[-1000, 1000]");
    assert_eq!(text("APID_YAW_K1"), "(0, 10000]");
    assert_eq!(text("CTRL_LAW"), "0 apid, 1 sta, 2 tanh");
    // Every parameter refuses a value far above its range with the bounds its text names.
    for p in ParamTable::describe() {
        let mut c = config();
        let huge = match p.kind {
            ParamType::Real32 => ParamValue::Real32(1e9),
            ParamType::Int32 => ParamValue::Int32(1_000_000_000),
        };
        let Err(ParamError::OutOfRange {
            min,
            max,
            min_exclusive,
        }) = ParamTable::set(&mut c, p.name, huge, false)
        else {
            panic!("{}: 1e9 accepted", p.name)
        };
        if p.range.starts_with(['[', '(']) {
            let open = if min_exclusive { '(' } else { '[' };
            let interval = format!("{open}{min}, {max}]");
            let field_max = p.range.contains("commander.") || p.range.contains("guidance.");
            assert!(
                field_max || p.range.starts_with(&interval),
                "{}: {} vs {interval}",
                p.name,
                p.range
            );
        } else {
            // A code list: its smallest and largest codes are the bounds.
            let codes: Vec<f64> = p
                .range
                .split(", ")
                .filter_map(|item| item.split(' ').next()?.parse().ok())
                .collect();
            let lo = codes.iter().copied().fold(f64::INFINITY, f64::min);
            let hi = codes.iter().copied().fold(f64::NEG_INFINITY, f64::max);
            assert_eq!((lo, hi, min_exclusive), (min, max, false), "{}", p.name);
        }
    }
}

// ---------------------------------------------------------------- file integrity

/// A saved file with MIS_TAKEOFF_ALT = 0.75, and its text.
fn saved(test: &str) -> (PathBuf, String, StackConfig) {
    let path = temp_path(test);
    let mut c = config();
    ParamTable::set(&mut c, "MIS_TAKEOFF_ALT", ParamValue::Real32(0.75), false).unwrap();
    file::save(&path, &c).unwrap();
    let text = std::fs::read_to_string(&path).unwrap();
    (path, text, c)
}

#[test]
fn a_saved_file_ends_with_an_integrity_record_counting_every_parameter() {
    let (path, text, c) = saved("record");
    assert!(text.starts_with(file::FORMAT_LINE));
    let last = text.lines().last().unwrap();
    let n = ParamTable::defs().len();
    assert!(
        last.starts_with(&format!("# integrity: count={n} sha256=")),
        "{last}"
    );
    assert_eq!(
        last.len(),
        format!("# integrity: count={n} sha256=").len() + 64
    );
    let mut loaded = config();
    let l = file::load_checked(&path, &mut loaded).unwrap();
    assert_eq!((l.applied, l.integrity), (n, file::Integrity::Verified));
    assert_eq!(snapshot(&loaded), snapshot(&c));
}

#[test]
fn a_file_cut_short_anywhere_is_refused_and_changes_nothing() {
    let (path, text, _) = saved("cut");
    let cuts: Vec<usize> = (0..text.len() - 1).step_by(7).collect();
    for cut in cuts {
        std::fs::write(&path, &text[..cut]).unwrap();
        let mut c = config();
        let before = snapshot(&c);
        let err = file::load(&path, &mut c).expect_err(&format!("cut at byte {cut}"));
        assert!(
            matches!(
                err,
                ParamFileError::Empty { .. }
                    | ParamFileError::Truncated { .. }
                    | ParamFileError::Corrupt { .. }
            ),
            "cut at {cut}: {err}"
        );
        assert!(err.to_string().contains("params.toml"), "{err}");
        assert_eq!(snapshot(&c), before, "cut at {cut}");
    }
    // Cut after the last value line: whole lines, valid TOML, still refused as cut short.
    let body_end = text.trim_end().rfind('\n').unwrap() + 1;
    std::fs::write(&path, &text[..body_end]).unwrap();
    let err = file::load(&path, &mut config()).unwrap_err();
    assert!(matches!(err, ParamFileError::Truncated { .. }), "{err}");
    // Losing only the final newline loses nothing.
    std::fs::write(&path, &text[..text.len() - 1]).unwrap();
    assert!(file::load(&path, &mut config()).is_ok());
}

#[test]
fn an_empty_file_and_a_changed_value_are_refused() {
    let (path, text, _) = saved("corrupt");
    for empty in ["", "\n  \n"] {
        std::fs::write(&path, empty).unwrap();
        let err = file::load(&path, &mut config()).unwrap_err();
        assert!(matches!(err, ParamFileError::Empty { .. }), "{err}");
        assert!(err.to_string().ends_with("params.toml is empty"), "{err}");
    }
    let changed = text.replace("MIS_TAKEOFF_ALT = 0.75", "MIS_TAKEOFF_ALT = 0.76");
    assert_ne!(changed, text);
    std::fs::write(&path, changed).unwrap();
    let err = file::load(&path, &mut config()).unwrap_err();
    assert!(matches!(err, ParamFileError::Corrupt { .. }), "{err}");
    assert!(err.to_string().contains("does not match"), "{err}");
    // A line lost from the middle.
    let lines: Vec<&str> = text.lines().filter(|l| !l.starts_with("MPC_")).collect();
    std::fs::write(&path, lines.join("\n") + "\n").unwrap();
    assert!(matches!(
        file::load(&path, &mut config()).unwrap_err(),
        ParamFileError::Corrupt { .. }
    ));
}

#[test]
fn a_file_without_format_line_and_record_is_accepted_as_unrecorded() {
    let (path, text, c) = saved("unrecorded");
    let lines: Vec<&str> = text.lines().collect();
    let hand = lines[1..lines.len() - 1].join("\n") + "\n";
    std::fs::write(&path, hand).unwrap();
    let mut loaded = config();
    let l = file::load_checked(&path, &mut loaded).unwrap();
    assert_eq!(l.integrity, file::Integrity::Unrecorded);
    assert_eq!(l.applied, ParamTable::defs().len());
    assert_eq!(snapshot(&loaded), snapshot(&c));
}

#[cfg(unix)]
#[test]
fn a_save_keeps_the_files_mode_and_a_read_only_file_is_not_replaced() {
    use std::os::unix::fs::PermissionsExt as _;
    let (path, _, c) = saved("mode");
    let mode = |p: &Path| std::fs::metadata(p).unwrap().permissions().mode() & 0o7777;
    std::fs::set_permissions(&path, std::fs::Permissions::from_mode(0o600)).unwrap();
    file::save(&path, &c).unwrap();
    assert_eq!(mode(&path), 0o600);
    std::fs::set_permissions(&path, std::fs::Permissions::from_mode(0o444)).unwrap();
    let before = std::fs::read(&path).unwrap();
    let mut changed = c.clone();
    ParamTable::set(
        &mut changed,
        "MIS_TAKEOFF_ALT",
        ParamValue::Real32(2.0),
        false,
    )
    .unwrap();
    let err = file::save(&path, &changed).unwrap_err();
    assert!(matches!(err, ParamFileError::ReadOnly { .. }), "{err}");
    assert_eq!(std::fs::read(&path).unwrap(), before);
    assert_eq!(mode(&path), 0o444);
    assert!(file::is_read_only(&path));
}

#[test]
fn a_stale_tmp_is_removed_and_a_refused_file_is_kept_aside_under_a_free_name() {
    let (path, text, _) = saved("aside");
    let tmp = file::tmp_path(&path).unwrap();
    std::fs::write(&tmp, "half").unwrap();
    assert!(file::remove_stale_tmp(&path).unwrap());
    assert!(!tmp.exists());
    assert!(!file::remove_stale_tmp(&path).unwrap());
    let first = file::keep_aside(&path).unwrap();
    assert_eq!(first, path.with_file_name("params.toml.bad-1"));
    assert!(!path.exists());
    std::fs::write(&path, "x").unwrap();
    let second = file::keep_aside(&path).unwrap();
    assert_eq!(second, path.with_file_name("params.toml.bad-2"));
    assert_eq!(std::fs::read_to_string(first).unwrap(), text);
    assert_eq!(std::fs::read_to_string(second).unwrap(), "x");
}
