//! The UDP ports of instance `i`'s links (`docs/sitl.md`, Many vehicles).
//!
//! PX4's layout (`ROMFS/px4fmu_common/init.d-posix/px4-rc.mavlink`): the GCS link binds
//! 18570 + i and sends to 14550; the API ("onboard", MAVSDK) link binds 14580 + i and sends
//! to 14540 + i. That API layout crosses at i = 40: instance 40's API link would bind 14620,
//! where instance 80's sends (and instance i + 40 would send to instance i's bind port). So
//! PX4's layout is kept for i < 40, and from 40 on the API link binds 16500 + i and sends to
//! 15500 + i (16540..=16753 and 15540..=15753 for i up to 253): apart from each other, from
//! PX4's ranges (14540..=14619), the GCS binds (18570..=18823), 14550 and the simulator's TCP
//! 4560 + i, for every instance a system id allows (1 + i ≤ 254).

/// The first instance past PX4's API layout.
pub const PX4_API_INSTANCES: u16 = 40;

/// The largest instance: its system id 1 + i must stay below the ground stations' 255.
pub const MAX_INSTANCE: u16 = 253;

/// The GCS link's bind port, 18570 + i (PX4's).
pub fn gcs_bind_port(instance: u16) -> Option<u16> {
    18570u16.checked_add(instance)
}

/// The API link's (bind, remote) ports: PX4's (14580 + i, 14540 + i) below
/// [`PX4_API_INSTANCES`], else (16500 + i, 15500 + i) (module doc).
pub fn api_ports(instance: u16) -> Option<(u16, u16)> {
    if instance < PX4_API_INSTANCES {
        Some((14580 + instance, 14540 + instance))
    } else {
        Some((
            16500u16.checked_add(instance)?,
            15500u16.checked_add(instance)?,
        ))
    }
}

/// The simulator's TCP port, 4560 + i (PX4's simulator API).
pub fn sim_port(instance: u16) -> Option<u16> {
    4560u16.checked_add(instance)
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::collections::BTreeSet;

    #[test]
    fn px4s_layout_below_40_and_no_port_shared_by_two_roles_up_to_instance_253() {
        assert_eq!(api_ports(0), Some((14580, 14540)));
        assert_eq!(api_ports(39), Some((14619, 14579)));
        assert_eq!(api_ports(40), Some((16540, 15540)));
        assert_eq!(api_ports(42), Some((16542, 15542)));
        let mut binds = BTreeSet::new();
        let mut remotes = BTreeSet::new();
        for i in 0..=MAX_INSTANCE {
            let (bind, remote) = api_ports(i).unwrap_or_default();
            assert!(binds.insert(bind), "API bind {bind} twice");
            assert!(binds.insert(gcs_bind_port(i).unwrap_or_default()));
            assert!(remotes.insert(remote), "API remote {remote} twice");
        }
        assert!(binds.is_disjoint(&remotes));
        assert!(!binds.contains(&14550));
        let tcp: BTreeSet<u16> = (0..=MAX_INSTANCE).filter_map(sim_port).collect();
        assert!(tcp.is_disjoint(&binds) && tcp.is_disjoint(&remotes));
        assert_eq!(tcp.last(), Some(&4813));
    }
}
