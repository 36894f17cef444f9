//! The geofence's zones in the local frame: inclusion and exclusion polygons and circles, as
//! uploaded in a fence plan (MAV_CMD_NAV_FENCE_*), checked at upload against the mission and
//! every step in flight (the failsafe monitor's `GF_ACTION`).
//!
//! PX4's rule (its `Geofence::checkPolygons`): a point is inside the fence when it is inside
//! at least one inclusion zone (if there is any) and inside no exclusion zone. The simple
//! fence (`GF_MAX_HOR_DIST`, `GF_MAX_VER_DIST`) is checked beside it, by the caller.
//!
//! North/east in metres of the local frame throughout.

/// One zone of the fence.
#[derive(Debug, Clone, PartialEq)]
pub enum Zone {
    /// A polygon, vertices in order (either winding), north/east, m.
    Polygon {
        /// The vehicle must stay inside (true) or outside (false).
        inclusion: bool,
        /// The vertices, at least 3.
        vertices_ne_m: Vec<[f64; 2]>,
    },
    /// A circle.
    Circle {
        /// The vehicle must stay inside (true) or outside (false).
        inclusion: bool,
        /// The centre, north/east, m.
        center_ne_m: [f64; 2],
        /// The radius, m.
        radius_m: f64,
    },
}

impl Zone {
    /// True for an inclusion zone.
    pub fn is_inclusion(&self) -> bool {
        match self {
            Zone::Polygon { inclusion, .. } | Zone::Circle { inclusion, .. } => *inclusion,
        }
    }

    /// True when `p` is inside the zone's area (a point on the border counts as inside).
    pub fn covers(&self, p: [f64; 2]) -> bool {
        match self {
            Zone::Circle {
                center_ne_m,
                radius_m,
                ..
            } => (p[0] - center_ne_m[0]).hypot(p[1] - center_ne_m[1]) <= *radius_m,
            Zone::Polygon { vertices_ne_m, .. } => point_in_polygon(p, vertices_ne_m),
        }
    }

    /// "inclusion circle", "exclusion polygon" …, for the operator's messages.
    pub fn name(&self) -> &'static str {
        match self {
            Zone::Polygon {
                inclusion: true, ..
            } => "inclusion polygon",
            Zone::Polygon {
                inclusion: false, ..
            } => "exclusion polygon",
            Zone::Circle {
                inclusion: true, ..
            } => "inclusion circle",
            Zone::Circle {
                inclusion: false, ..
            } => "exclusion circle",
        }
    }
}

/// Even-odd ray casting along +east; the border counts as inside.
fn point_in_polygon(p: [f64; 2], v: &[[f64; 2]]) -> bool {
    let n = v.len();
    if n < 3 {
        return false;
    }
    let mut inside = false;
    for i in 0..n {
        let a = v[i];
        let b = v[(i + n - 1) % n];
        if on_segment(p, a, b) {
            return true;
        }
        if (a[0] > p[0]) != (b[0] > p[0]) {
            let e_cross = a[1] + (p[0] - a[0]) / (b[0] - a[0]) * (b[1] - a[1]);
            if p[1] < e_cross {
                inside = !inside;
            }
        }
    }
    inside
}

fn on_segment(p: [f64; 2], a: [f64; 2], b: [f64; 2]) -> bool {
    const EPS_M: f64 = 1e-9;
    let cross = (b[0] - a[0]) * (p[1] - a[1]) - (b[1] - a[1]) * (p[0] - a[0]);
    let within = p[0] >= a[0].min(b[0]) - EPS_M
        && p[0] <= a[0].max(b[0]) + EPS_M
        && p[1] >= a[1].min(b[1]) - EPS_M
        && p[1] <= a[1].max(b[1]) + EPS_M;
    within && cross.abs() <= EPS_M * (b[0] - a[0]).hypot(b[1] - a[1]).max(1.0)
}

/// Where a point breaks the fence.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Breach {
    /// Outside every inclusion zone (there is at least one).
    OutsideInclusion,
    /// Inside an exclusion zone.
    InsideExclusion {
        /// Its index in [`Geofence::zones`].
        index: usize,
        /// "exclusion polygon" or "exclusion circle".
        zone: &'static str,
    },
}

/// The operator's words: "outside the inclusion zones", "inside exclusion circle 2".
impl std::fmt::Display for Breach {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Breach::OutsideInclusion => write!(f, "outside the inclusion zones"),
            Breach::InsideExclusion { index, zone } => write!(f, "inside {zone} {}", index + 1),
        }
    }
}

/// The zones of one fence plan.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Geofence {
    zones: Vec<Zone>,
}

/// Legs are checked at points this far apart, m (and at both ends): far finer than any
/// zone the Mambo's 10 m envelope can hold.
const LEG_STEP_M: f64 = 0.05;

impl Geofence {
    /// A fence of these zones (none: no zone fence).
    pub fn new(zones: Vec<Zone>) -> Self {
        Self { zones }
    }

    /// The zones.
    pub fn zones(&self) -> &[Zone] {
        &self.zones
    }

    /// True when there are no zones.
    pub fn is_empty(&self) -> bool {
        self.zones.is_empty()
    }

    /// Where `p` breaks the fence; None when it is inside.
    pub fn breach(&self, p: [f64; 2]) -> Option<Breach> {
        if let Some(index) = self
            .zones
            .iter()
            .position(|z| !z.is_inclusion() && z.covers(p))
        {
            let zone = self.zones[index].name();
            return Some(Breach::InsideExclusion { index, zone });
        }
        let mut inclusions = self.zones.iter().filter(|z| z.is_inclusion()).peekable();
        if inclusions.peek().is_some() && !inclusions.any(|z| z.covers(p)) {
            return Some(Breach::OutsideInclusion);
        }
        None
    }

    /// The first point of the straight leg `a` → `b` that breaks the fence, and how; None
    /// when the whole leg is inside.
    pub fn leg_breach(&self, a: [f64; 2], b: [f64; 2]) -> Option<([f64; 2], Breach)> {
        if self.zones.is_empty() {
            return None;
        }
        let len = (b[0] - a[0]).hypot(b[1] - a[1]);
        let steps = if len.is_finite() {
            ((len / LEG_STEP_M).ceil() as usize).clamp(1, 1_000_000)
        } else {
            1
        };
        (0..=steps).find_map(|i| {
            let t = i as f64 / steps as f64;
            let p = [a[0] + (b[0] - a[0]) * t, a[1] + (b[1] - a[1]) * t];
            self.breach(p).map(|w| (p, w))
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn square(inclusion: bool, half_m: f64) -> Zone {
        Zone::Polygon {
            inclusion,
            vertices_ne_m: vec![
                [-half_m, -half_m],
                [-half_m, half_m],
                [half_m, half_m],
                [half_m, -half_m],
            ],
        }
    }

    #[test]
    fn a_point_is_inside_when_inside_an_inclusion_and_outside_every_exclusion() {
        let f = Geofence::new(vec![
            square(true, 4.0),
            Zone::Circle {
                inclusion: false,
                center_ne_m: [2.0, 2.0],
                radius_m: 1.0,
            },
        ]);
        assert_eq!(f.breach([0.0, 0.0]), None);
        assert_eq!(f.breach([4.0, 0.0]), None, "the border counts as inside");
        assert_eq!(f.breach([4.1, 0.0]), Some(Breach::OutsideInclusion));
        let b = f.breach([2.5, 2.5]).expect("in the exclusion circle");
        assert_eq!(b.to_string(), "inside exclusion circle 2");
        // Two inclusion zones: their union.
        let two = Geofence::new(vec![
            square(true, 1.0),
            Zone::Circle {
                inclusion: true,
                center_ne_m: [10.0, 0.0],
                radius_m: 2.0,
            },
        ]);
        assert_eq!(two.breach([11.0, 0.0]), None);
        assert_eq!(two.breach([5.0, 0.0]), Some(Breach::OutsideInclusion));
        assert_eq!(Geofence::default().breach([1e6, 1e6]), None);
    }

    #[test]
    fn a_leg_across_an_exclusion_zone_breaks_the_fence_where_it_enters() {
        let f = Geofence::new(vec![square(false, 1.0)]);
        let (p, b) = f.leg_breach([-5.0, 0.0], [5.0, 0.0]).expect("a breach");
        assert_eq!(b.to_string(), "inside exclusion polygon 1");
        assert!((p[0] + 1.0).abs() <= LEG_STEP_M, "{p:?}");
        assert_eq!(f.leg_breach([-5.0, 2.0], [5.0, 2.0]), None);
        // A concave polygon: the leg between its arms leaves it.
        let u = Geofence::new(vec![Zone::Polygon {
            inclusion: true,
            vertices_ne_m: vec![
                [0.0, 0.0],
                [0.0, 3.0],
                [3.0, 3.0],
                [3.0, 2.0],
                [1.0, 2.0],
                [1.0, 1.0],
                [3.0, 1.0],
                [3.0, 0.0],
            ],
        }]);
        assert_eq!(u.breach([2.5, 0.5]), None);
        assert_eq!(u.breach([2.5, 2.5]), None);
        let (_, b) = u.leg_breach([2.5, 0.5], [2.5, 2.5]).expect("leaves the U");
        assert_eq!(b, Breach::OutsideInclusion);
    }
}
