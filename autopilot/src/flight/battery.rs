//! A battery estimate for telemetry: the Mambo's 1-cell 660 mAh LiPo, drained by the power
//! that the commanded thrust needs. Power per rotor is momentum theory's induced power
//! T^1.5 / sqrt(2·ρ·A), divided by an overall efficiency, plus a constant avionics draw.
//! The constants are engineering choices that give a hover draw of about 3 A, i.e. about
//! 12 minutes of hover, in line with Parrot's quoted 8–10 minutes of flight. Voltage falls
//! linearly from 4.2 V (full) to 3.5 V (empty) with the charge, less the I·R sag.

/// Battery model settings.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BatteryModel {
    /// Capacity, A·h.
    pub capacity_ah: f64,
    /// Open-circuit voltage when full, V.
    pub full_v: f64,
    /// Open-circuit voltage when empty, V.
    pub empty_v: f64,
    /// Internal resistance, Ω.
    pub resistance_ohm: f64,
    /// Draw of the avionics while armed, A.
    pub avionics_a: f64,
    /// Rotor disc area, m² (66 mm propellers).
    pub disc_area_m2: f64,
    /// Air density, kg/m³ (Table 3).
    pub air_density_kg_m3: f64,
    /// Overall electrical-to-induced-power efficiency.
    pub efficiency: f64,
}

impl Default for BatteryModel {
    fn default() -> Self {
        Self {
            capacity_ah: 0.66,
            full_v: 4.2,
            empty_v: 3.5,
            resistance_ohm: 0.05,
            avionics_a: 0.3,
            disc_area_m2: std::f64::consts::PI * 0.033 * 0.033,
            air_density_kg_m3: 1.184,
            efficiency: 0.25,
        }
    }
}

/// What the battery reports.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct BatteryState {
    /// Terminal voltage, V.
    pub voltage_v: f64,
    /// Current drawn, A.
    pub current_a: f64,
    /// Charge left, 0..1.
    pub remaining: f64,
    /// Charge used since start, mA·h.
    pub consumed_mah: f64,
}

/// The battery estimate.
#[derive(Debug, Clone)]
pub struct Battery {
    model: BatteryModel,
    used_ah: f64,
    state: BatteryState,
}

impl Battery {
    /// A full battery.
    pub fn new(model: BatteryModel) -> Self {
        let mut b = Self {
            model,
            used_ah: 0.0,
            state: BatteryState::default(),
        };
        b.update(0.0, false, 0.0);
        b
    }

    /// The latest state.
    pub fn state(&self) -> BatteryState {
        self.state
    }

    /// A new capacity (a parameter changed); the charge used so far stays used.
    pub fn set_capacity(&mut self, capacity_ah: f64) {
        if capacity_ah.is_finite() && capacity_ah > 0.0 {
            self.model.capacity_ah = capacity_ah;
        }
    }

    /// Advance by `dt_s` with the total commanded thrust `thrust_n` (N, all four rotors).
    pub fn update(&mut self, thrust_n: f64, armed: bool, dt_s: f64) {
        let m = self.model;
        let per_rotor = (thrust_n.max(0.0) / 4.0).min(10.0);
        let induced_w =
            4.0 * per_rotor.powf(1.5) / (2.0 * m.air_density_kg_m3 * m.disc_area_m2).sqrt();
        let remaining = (1.0 - self.used_ah / m.capacity_ah).clamp(0.0, 1.0);
        let open_v = m.empty_v + (m.full_v - m.empty_v) * remaining;
        let current_a = if armed {
            m.avionics_a + induced_w / m.efficiency / open_v
        } else {
            0.0
        };
        self.used_ah += current_a * dt_s.max(0.0) / 3600.0;
        self.state = BatteryState {
            voltage_v: open_v - current_a * m.resistance_ohm,
            current_a,
            remaining,
            consumed_mah: self.used_ah * 1000.0,
        };
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn hover_draws_about_three_amps_and_a_minute_of_hover_uses_about_fifty_mah() {
        let mut b = Battery::new(BatteryModel::default());
        let hover_n = 0.063 * 9.81;
        for _ in 0..12_000 {
            b.update(hover_n, true, 0.005);
        }
        let s = b.state();
        assert!((2.0..4.0).contains(&s.current_a), "{s:?}");
        assert!((35.0..70.0).contains(&s.consumed_mah), "{s:?}");
        assert!(s.voltage_v < 4.2 && s.voltage_v > 3.9, "{s:?}");
    }

    #[test]
    fn a_disarmed_vehicle_draws_nothing() {
        let mut b = Battery::new(BatteryModel::default());
        b.update(0.6, false, 10.0);
        assert_eq!(b.state().current_a, 0.0);
        assert_eq!(b.state().remaining, 1.0);
    }
}
