use std::path::PathBuf;

use autopilot::ControllerKind;
use config_loader::load_toml;
use simulator::world::WorldFile;

use super::draw::{DrawRanges, WindChoice};
use super::*;
use crate::paper::{Experiment, PlantChoice};

fn config() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../config")
}

fn spec(flights: usize, duration_s: f64) -> CampaignSpec {
    CampaignSpec {
        seed: 5,
        flights,
        controllers: vec![
            ControllerKind::Apid,
            ControllerKind::Sta,
            ControllerKind::Tanh,
        ],
        ranges: DrawRanges {
            mass_inertia_levels: vec![0.5, 1.0],
            motor_spread: 0.1,
            winds: WindChoice::ALL.to_vec(),
            noise_levels: vec![0.0, 1.0, 2.0],
        },
        paper_perturbation: false,
        scenario: "paper-circle".into(),
        plant: PlantChoice::Mambo,
        params: "table4.toml".into(),
        duration_s,
        fail_rms_m: 0.25,
        stack: crate::campaign::Stack::Harness,
    }
}

/// The campaign `s` on the shipped paper circle, Mambo plant and Table 4 set.
pub(crate) fn campaign(s: CampaignSpec) -> Campaign {
    let cfg = config();
    let exp = Experiment::load(
        &cfg,
        PlantChoice::Mambo,
        &cfg.join("scenarios/paper-circle.toml"),
        &cfg.join("controllers/table4.toml"),
    )
    .unwrap();
    let world: WorldFile = load_toml(&cfg.join("world/mambo.toml")).unwrap();
    Campaign::new(s, exp, world.wind).unwrap()
}

#[test]
fn two_shards_merged_give_the_unsharded_summary_byte_for_byte() {
    let c = campaign(spec(12, 4.0));
    let whole = c.run(Shard::ALL, || {});
    let a = c.run(Shard { k: 1, n: 2 }, || {});
    let b = c.run(Shard { k: 2, n: 2 }, || {});
    assert_eq!(a.flights.len() + b.flights.len(), 12);
    assert!(a.flights.iter().all(|f| f.index % 2 == 0));
    // Through JSON, as the files travel between machines.
    let reread = |f: &FlightsFile| -> FlightsFile {
        serde_json::from_str(&serde_json::to_string(f).unwrap()).unwrap()
    };
    let merged = merge(vec![reread(&b), reread(&a)]).unwrap();
    assert_eq!(merged, whole);
    let s1 = serde_json::to_string(&summarise(&whole)).unwrap();
    let s2 = serde_json::to_string(&summarise(&merged)).unwrap();
    assert_eq!(s1, s2);
}

#[test]
fn merge_refuses_missing_repeated_or_foreign_shards() {
    let c = campaign(spec(6, 1.0));
    let a = c.run(Shard { k: 1, n: 2 }, || {});
    let b = c.run(Shard { k: 2, n: 2 }, || {});
    let missing = merge(vec![a.clone()]).unwrap_err().to_string();
    assert!(missing.contains("shard 2/2 is missing"), "{missing}");
    let twice = merge(vec![a.clone(), a.clone(), b.clone()])
        .unwrap_err()
        .to_string();
    assert!(twice.contains("given twice"), "{twice}");
    let mut other = spec(6, 1.0);
    other.seed = 6;
    let foreign = campaign(other).run(Shard { k: 2, n: 2 }, || {});
    let e = merge(vec![a, foreign]).unwrap_err().to_string();
    assert!(e.contains("another campaign"), "{e}");
}

#[test]
fn a_flight_is_a_pure_function_of_its_index_and_the_laws_share_each_draw() {
    let c = campaign(spec(6, 3.0));
    let (r1, _) = c.fly(4, false);
    let (r2, _) = c.fly(4, false);
    assert_eq!(r1, r2);
    // Flights 3, 4, 5 are draw 1 flown by APID, STA and TanH.
    let (r3, _) = c.fly(3, false);
    assert_eq!(r3.draw, r1.draw);
    assert_eq!(r3.controller, ControllerKind::Apid);
    assert_eq!(r1.controller, ControllerKind::Sta);
    assert_ne!(r3.ise_pos, r1.ise_pos);
}

#[test]
fn a_heavier_truth_than_nominal_changes_the_tracking_error() {
    let mut s = spec(3, 5.0);
    s.ranges.mass_inertia_levels = vec![0.0];
    s.ranges.motor_spread = 0.0;
    s.ranges.winds = vec![WindChoice::None];
    s.ranges.noise_levels = vec![0.0];
    let nominal = campaign(s.clone()).fly(0, false).0;
    assert_eq!(nominal.draw.mass_scale, 1.0);
    s.ranges.mass_inertia_levels = vec![0.5];
    let perturbed = campaign(s).fly(0, false).0;
    assert_ne!(perturbed.draw.mass_scale, 1.0);
    assert!(
        (perturbed.ise.z - nominal.ise.z).abs() > 1e-6 * nominal.ise.z,
        "ISE z {} vs {}",
        perturbed.ise.z,
        nominal.ise.z
    );
}

#[test]
fn the_summary_counts_divergences_per_law_and_level() {
    let c = campaign(spec(6, 1.0));
    let mut file = c.run(Shard::ALL, || {});
    // Mark flight 1 (STA, level 0.5: draw 0) diverged.
    file.flights[1].diverged = true;
    let s = summarise(&file);
    assert_eq!(s.levels.len(), 2);
    let l0 = &s.levels[0];
    assert_eq!(l0.mass_inertia_level, 0.5);
    let sta = l0
        .laws
        .iter()
        .find(|l| l.controller == ControllerKind::Sta)
        .unwrap();
    assert_eq!((sta.flights, sta.diverged), (1, 1));
    assert_eq!(sta.diverged_fraction, 1.0);
    assert_eq!((sta.failed, sta.failed_fraction), (1, 1.0));
    assert!(sta.iae_pos.is_none());
    assert_ne!(l0.most_robust, Some(ControllerKind::Sta));
    assert_eq!(s.answer.len(), 2);
}

#[test]
fn a_nominal_truth_takes_off_and_a_flight_below_the_take_off_height_counts_as_grounded() {
    let mut s = spec(3, 5.0);
    s.ranges.mass_inertia_levels = vec![0.0];
    s.ranges.motor_spread = 0.0;
    s.ranges.winds = vec![WindChoice::None];
    s.ranges.noise_levels = vec![0.0];
    let mut file = campaign(s).run(Shard::ALL, || {});
    // APID climbs to the circle's 1 m within 5 s.
    let apid = file.flights[0].max_height_m.unwrap();
    assert!(apid > 0.8 && apid < 1.3, "APID rose {apid} m");
    assert!(!file.flights[0].grounded());
    // The rule is on the recorded height: at most TAKE_OFF_HEIGHT_M is grounded; a flight file
    // written before the height was recorded counts none.
    file.flights[1].max_height_m = Some(TAKE_OFF_HEIGHT_M);
    file.flights[2].max_height_m = None;
    assert!(file.flights[1].grounded());
    assert!(!file.flights[2].grounded());
    let laws = &summarise(&file).levels[0].laws;
    let grounded: Vec<usize> = laws.iter().map(|l| l.grounded).collect();
    assert_eq!(grounded, vec![0, 1, 0]);
}

#[test]
fn flight_files_without_the_height_still_read() {
    let c = campaign(spec(3, 1.0));
    let file = c.run(Shard::ALL, || {});
    let mut v = serde_json::to_value(&file).unwrap();
    for f in v["flights"].as_array_mut().unwrap() {
        f.as_object_mut().unwrap().remove("max_height_m");
    }
    let old: FlightsFile = serde_json::from_value(v).unwrap();
    assert!(old.flights.iter().all(|f| f.max_height_m.is_none()));
    assert_eq!(old.flights[0].iae_pos, file.flights[0].iae_pos);
}

#[test]
fn the_plant_reads_and_writes_as_the_lowercase_names_campaign_files_hold() {
    for (plant, name) in [(PlantChoice::Paper, "paper"), (PlantChoice::Mambo, "mambo")] {
        assert_eq!(
            serde_json::to_string(&plant).unwrap(),
            format!("\"{name}\"")
        );
        let read: PlantChoice = serde_json::from_str(&format!("\"{name}\"")).unwrap();
        assert_eq!(read, plant);
        assert_eq!(plant.name(), name);
        let parsed = <PlantChoice as clap::ValueEnum>::from_str(name, false).unwrap();
        assert_eq!(parsed, plant);
    }
    assert!(serde_json::from_str::<PlantChoice>("\"rotorpy\"").is_err());
}

#[test]
fn shards_parse_as_k_of_n() {
    assert_eq!("2/4".parse::<Shard>().unwrap(), Shard { k: 2, n: 4 });
    for bad in ["0/2", "3/2", "1/0", "x/2", "2"] {
        assert!(bad.parse::<Shard>().is_err(), "{bad}");
    }
}

#[test]
fn distributions_use_the_nearest_rank() {
    let d = Distribution::of(&[5.0, 1.0, 4.0, 2.0, 3.0]).unwrap();
    assert_eq!(
        (d.min, d.p25, d.median, d.p75, d.max),
        (1.0, 2.0, 3.0, 4.0, 5.0)
    );
    assert_eq!(d.mean, 3.0);
    assert!(Distribution::of(&[]).is_none());
}
